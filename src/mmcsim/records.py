r"""Declarations of states, parameters and signals, from which every layout is derived.

Each quantity that crosses the boundary between Python and the compiled loop is declared once,
as a :class:`Var`: its name (in the paper's notation where it has one), unit, description,
shape and, for a recorded signal, the rate at which it is sampled. A :class:`Record` is an
ordered list of them and turns into

- a numpy structured dtype (:attr:`Record.dtype`) that numba compiles into field offsets, so a
  kernel reads ``st.theta_pll`` or ``meas.v_sum[j]`` instead of ``s[s0 + K_THETA]``: a
  misspelt or missing field is a compile-time error, and no offset is ever kept by hand;
- the result variables and their units (``mmcsim.sim.signals``), the export channel
  information (``mmcsim.io.signals``) and the tables of the documentation
  (:meth:`Record.markdown`).

Records may nest: a field whose ``record`` is another :class:`Record` becomes a nested
structured field. Compiled code copies a sub-record with :func:`copy_record`
(``copy_record(ls.held, ls.out)``): numba's own assignment ``ls.held = ls.out`` moves it one
byte at a time.

Dimension names follow the result datasets: a trailing length 3 is ``phase`` (a, b, c), a
trailing length 6 is ``arm`` (ua, ub, uc, la, lb, lc); any other shape needs explicit ``dims``.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import numpy as np
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

#: Sampling rate names of recorded signals.
RATES = ("plant", "control", "derived")

_DEFAULT_DIMS = {(): (), (3,): ("phase",), (6,): ("arm",)}


@dataclass(frozen=True)
class Var:
    """One declared quantity: a state, a parameter or a signal.

    Parameters
    ----------
    name : str
        Field name (a Python identifier), in the paper's notation where it has one.
    unit : str
        SI unit (``"1"`` for dimensionless, ``""`` for an index or a flag).
    description : str
        One line, used for ``long_name`` attributes, export channels and the docs.
    shape : tuple of int
        Shape of the field; ``()`` for a scalar.
    dims : tuple of str, optional
        Dimension names of the shape; default ``("phase",)`` for (3,), ``("arm",)`` for (6,),
        ``name_0, name_1, ...`` otherwise.
    dtype : str
        numpy type code of the elements: ``"f8"``, ``"i8"`` or ``"c16"`` (a complex phasor,
        two 8-byte words; flags are ``i8`` 0/1: numba has no boolean sub-arrays, and 8-byte
        words keep every record aligned and packed).
    rate : str
        For recorded signals, one of :data:`RATES`: sampled at every plant step (``plant``),
        at the controller rate (``control``, held in between) or computed from other signals
        (``derived``).
    record : Record, optional
        Make this field a nested record (``shape`` and ``dtype`` are then ignored).
    """

    name: str
    unit: str = ""
    description: str = ""
    shape: tuple[int, ...] = ()
    dims: tuple[str, ...] | None = None
    dtype: str = "f8"
    rate: str = "plant"
    record: Record | None = None

    def __post_init__(self) -> None:
        if not self.name.isidentifier():
            raise ValueError(f"field name {self.name!r} is not an identifier")
        if self.rate not in RATES:
            raise ValueError(f"field {self.name!r}: rate {self.rate!r} is not one of {RATES}")
        if self.dtype not in ("f8", "i8", "c16"):
            raise ValueError(f"field {self.name!r}: dtype {self.dtype!r} is not 'f8', 'i8' "
                             "or 'c16'")
        if isinstance(self.shape, int):
            object.__setattr__(self, "shape", (self.shape,))
        if self.dims is None and self.record is None:
            dims = _DEFAULT_DIMS.get(self.shape)
            if dims is None:  # states and scratch: dimension names only label the docs
                dims = tuple(f"{self.name}_{i}" for i in range(len(self.shape)))
            object.__setattr__(self, "dims", dims)
        if self.dims is not None and self.record is None and len(self.dims) != len(self.shape):
            raise ValueError(f"field {self.name!r}: dims {self.dims} do not match {self.shape}")

    @property
    def size(self) -> int:
        """Number of scalar elements (of a nested record: its total)."""
        if self.record is not None:
            return self.record.size
        return int(np.prod(self.shape, dtype=np.int64)) if self.shape else 1

    @property
    def words(self) -> int:
        """Number of 8-byte words it occupies (a complex element is two)."""
        if self.record is not None:
            return self.record.words
        return self.size * (2 if self.dtype == "c16" else 1)

    def numpy_field(self) -> tuple:
        """The ``(name, dtype[, shape])`` tuple of a numpy structured dtype."""
        if self.record is not None:
            return (self.name, self.record.dtype)
        if self.shape:
            return (self.name, self.dtype, self.shape)
        return (self.name, self.dtype)


class Record:
    """An ordered set of :class:`Var` declarations with the layouts derived from it.

    Parameters
    ----------
    name : str
        Name of the record (used in messages and docs).
    fields : iterable of Var
        The declarations, in memory order. Names must be unique.
    doc : str
        One line saying what the record holds and who writes it.
    """

    def __init__(self, name: str, fields: Iterable[Var], doc: str = "") -> None:
        self.name = name
        self.fields: tuple[Var, ...] = tuple(fields)
        self.doc = doc
        seen: set[str] = set()
        for f in self.fields:
            if f.name in seen:
                raise ValueError(f"record {name!r}: field {f.name!r} declared twice")
            seen.add(f.name)
        # 8-byte fields only: the dtype is aligned (numba emits aligned loads) and packed at
        # once, so every offset is 8 times the number of elements before it
        self.dtype = np.dtype([f.numpy_field() for f in self.fields], align=True)
        if self.dtype.itemsize != 8 * self.words:
            raise ValueError(f"record {name!r}: fields must be 8-byte types (f8, i8) or c16")

    # ------------------------------------------------------------------------------ access
    def __iter__(self) -> Iterator[Var]:
        return iter(self.fields)

    def __len__(self) -> int:
        return len(self.fields)

    def __contains__(self, name: object) -> bool:
        return any(f.name == name for f in self.fields)

    def __getitem__(self, name: str) -> Var:
        for f in self.fields:
            if f.name == name:
                return f
        raise KeyError(f"record {self.name!r} has no field {name!r}")

    def __repr__(self) -> str:
        return f"<Record {self.name}: {len(self.fields)} fields, {self.dtype.itemsize} bytes>"

    @property
    def names(self) -> tuple[str, ...]:
        """Field names in order."""
        return tuple(f.name for f in self.fields)

    @property
    def size(self) -> int:
        """Total number of scalar elements."""
        return sum(f.size for f in self.fields)

    @property
    def words(self) -> int:
        """Total number of 8-byte words (the record's size in bytes over 8)."""
        return sum(f.words for f in self.fields)

    def zeros(self, n: int | None = None) -> np.ndarray:
        """A zero-filled record (``n`` None: a 1-element array; index ``[0]`` for the record).

        Parameters
        ----------
        n : int, optional
            Number of rows; default one row.

        Returns
        -------
        ndarray
            Structured array of :attr:`dtype`.
        """
        return np.zeros(1 if n is None else n, dtype=self.dtype)

    def pick(self, names: Iterable[str], name: str, doc: str = "") -> Record:
        """A new record made of some of this record's declarations (same Var objects).

        Parameters
        ----------
        names : iterable of str
            Fields to take, in the new order.
        name, doc : str
            Name and description of the new record.

        Returns
        -------
        Record
        """
        return Record(name, [self[n] for n in names], doc)

    def markdown(self) -> str:
        """A Markdown table of the declarations (name, shape, unit, description)."""
        rows = ["| name | shape | unit | description |", "|---|---|---|---|"]
        for f in self.fields:
            shape = f.record.name if f.record is not None else (
                "×".join(str(s) for s in f.shape) or "scalar")
            if f.dtype == "c16" and f.record is None:
                shape = "complex" if shape == "scalar" else f"{shape} complex"
            rows.append(f"| `{f.name}` | {shape} | {f.unit or '–'} | {f.description} |")
        return "\n".join(rows)


def set_fields(rec: np.void | np.ndarray, **values) -> None:
    """Assign named fields of a record (Python side), checking names and shapes.

    Parameters
    ----------
    rec : numpy.void or ndarray
        A record (``arr[0]``) or a 1-element structured array.
    **values
        ``field=value``; arrays must have the field's shape.
    """
    r = rec[0] if isinstance(rec, np.ndarray) else rec
    names = r.dtype.names
    for key, val in values.items():
        if key not in names:
            raise KeyError(f"record has no field {key!r}; fields are {names}")
        target = r[key]
        if isinstance(target, np.ndarray):
            arr = np.asarray(val)
            if arr.shape != target.shape:
                raise ValueError(f"field {key!r} has shape {target.shape}, got {arr.shape}")
            target[...] = arr
        else:
            r[key] = val


@intrinsic
def copy_record(typingctx, dst, src):
    """Copy the record ``src`` into ``dst`` (compiled code; both of one record type).

    One ``memcpy`` of the record's size, 8-byte aligned (every field is an 8-byte word,
    :class:`Record`), which LLVM turns into a few vector moves. numba's assignment of a
    sub-record (``ls.held = ls.out``) loads and stores it one byte at a time; the 8-byte
    reads of the copy that follow cannot be served from those byte stores and wait for them
    to drain: on an AMD Zen 5 host 31 % of the averaged loop's samples (``perf record -e
    cpu-clock``) fell on the first stores after such a copy, and the loop took 554-594 ns per
    plant step against 339-437 with this copy (benchmarks/bench_loop_target.py, alternated).

    Parameters
    ----------
    dst, src : numba Record
        Records of the same dtype (e.g. two sub-records of one kind).
    """
    if not (isinstance(dst, types.Record) and dst == src):
        return None
    sig = types.void(dst, src)

    def codegen(context, builder, signature, args):
        size = context.get_constant(types.intp, signature.args[0].size)
        cgutils.raw_memcpy(builder, args[0], args[1], size, 1, align=8)
        return context.get_dummy_value()

    return sig, codegen
