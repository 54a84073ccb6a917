"""Keep numba's on-disk cache consistent with the source tree.

numba keys the cached machine code of a function on its own source file only. The engine's
loop inlines the plant, the controller and the reference kernels from other files, so after an
edit of, say, ``control/controller.py`` the cached loop would silently keep the old controller.
:func:`invalidate_stale` guards against that: it fingerprints every module of the package
that defines compiled functions and, when the fingerprint differs from the one stored beside
the cache, empties the cache index of every compiled function of the package, so that the next
call recompiles (about a minute) instead of running stale code.
"""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

_STAMP = "mmcsim-source.sha256"


def _dispatchers() -> list:
    from numba.core.registry import CPUDispatcher

    out = []
    for name, mod in list(sys.modules.items()):
        if not (name == "mmcsim" or name.startswith("mmcsim.")) or mod is None:
            continue
        for obj in list(vars(mod).values()):
            if isinstance(obj, CPUDispatcher) and getattr(obj, "_cache", None) is not None \
                    and obj.__module__ == name:
                out.append(obj)
    return out


def source_fingerprint(package_dir: Path | None = None) -> str:
    """SHA-256 of the sources of the package's modules that define compiled functions.

    Parameters
    ----------
    package_dir : Path, optional
        The package folder (default: this package).

    Returns
    -------
    str
        Hex digest.
    """
    root = Path(package_dir or Path(__file__).parent)
    h = hashlib.sha256()
    for p in sorted(root.rglob("*.py")):
        data = p.read_bytes()
        if b"njit" in data:
            h.update(str(p.relative_to(root)).encode())
            h.update(data)
    return h.hexdigest()


def invalidate_stale(anchor, package_dir: Path | None = None) -> bool:
    """Empty the package's numba cache indexes if the sources changed since they were written.

    Parameters
    ----------
    anchor : numba dispatcher
        A compiled function of the package whose cache folder holds the fingerprint.
    package_dir : Path, optional
        The package folder (default: this package).

    Returns
    -------
    bool
        True if the caches were invalidated.
    """
    cache = getattr(anchor, "_cache", None)
    path = getattr(cache, "cache_path", None)
    if not path:
        return False
    stamp = Path(path) / _STAMP
    fp = source_fingerprint(package_dir)
    try:
        if stamp.read_text().strip() == fp:
            return False
    except OSError:
        pass
    for d in _dispatchers():
        try:
            d._cache.flush()
        except OSError:  # a read-only cache folder: numba then does not cache either
            pass
    try:
        stamp.parent.mkdir(parents=True, exist_ok=True)
        tmp = stamp.with_suffix(f".tmp{id(stamp)}")
        tmp.write_text(fp + "\n")
        tmp.replace(stamp)
    except OSError:
        pass
    return True
