r"""The one place where names become paths.

Every file mmcsim writes lies inside a folder the user chose (``--out``, the folder of the
result being exported or plotted) or the default ``out/``. Names that come from inputs (a
scenario's ``name``, a study's ``name``, the ``scenario`` attribute of a loaded result) only
ever become *one* file-name component, through this module:

- :func:`check_name` validates a name where it is given (scenario and study files, ``--set
  name=...``) and refuses one that could not be a file name: empty, longer than
  :data:`NAME_MAX_CHARS`, containing ``/``, ``\\``, a control character or NUL, or starting
  with ``.`` (which also refuses ``.`` and ``..``);
- :func:`name_component` turns any text (e.g. the name stored in an older result file) into a
  safe component: characters other than letters, digits and ``. _ + -`` become ``_``, leading
  dots are dropped and the result is at most :data:`COMPONENT_MAX_BYTES` bytes;
- :func:`inside` joins components under a folder and refuses any result outside it;
- :func:`user_path` checks a path typed by the user (no NUL, not empty, no component and no
  whole path longer than the file system takes);
- :func:`input_file` and :func:`input_folder` check a path to be read: it exists and is a
  regular file (not a folder, a FIFO, a device such as ``/dev/zero`` or a loop of symbolic
  links), or a folder; the message says which it is;
- :func:`check_output_folder` checks before any work that a folder can be created and written.
"""

from __future__ import annotations

import errno
import hashlib
import os
import re
import stat
from pathlib import Path

from mmcsim._text import shown, shown_path

#: Longest scenario or study name, in characters. A run's default folder is
#: ``out/<name>-m<method>-<model>`` and every path component must stay below the 255 bytes of
#: common file systems (ext4, APFS, NTFS), with room for the suffixes mmcsim adds.
NAME_MAX_CHARS = 100
#: Longest component :func:`name_component` returns, in UTF-8 bytes (255 minus room for
#: prefixes and suffixes such as ``<folder>_`` and ``.cfg``).
COMPONENT_MAX_BYTES = 150
#: Longest path component accepted in a user path (the usual file-system limit).
FS_COMPONENT_MAX_BYTES = 255
#: Longest whole path accepted in a user path, in bytes once made absolute (Linux's PATH_MAX,
#: 4096 including the final NUL; longer paths fail in the system calls with "File name too
#: long").
FS_PATH_MAX_BYTES = 4095

_FORBIDDEN = re.compile(r"[\x00-\x1f\x7f/\\]")
_UNSAFE = re.compile(r"[^\w.+-]")

NAME_RULE = (f"a name of 1-{NAME_MAX_CHARS} characters without '/', '\\', control characters "
             "or a leading '.'")


def check_name(value: object, key: str = "name", source: str | None = None) -> str:
    """Validate a name that becomes part of file names (scenario and study names).

    Parameters
    ----------
    value : object
        The name as given.
    key : str
        The key it was given under, for the message (``"name"``, ``"study.name"``).
    source : str, optional
        The file it came from, for the message.

    Returns
    -------
    str
        The name, unchanged.

    Raises
    ------
    ValueError
        One line naming the file, the key, the value and what is allowed.
    """
    prefix = f"{source}: " if source else ""
    if not isinstance(value, str):
        raise ValueError(f"{prefix}parameter {shown(key)} = {shown(value, 60)} is not allowed: "
                         f"must be a string, {NAME_RULE}")
    why = ""
    if not value:
        why = "it is empty"
    elif len(value) > NAME_MAX_CHARS:
        why = f"it has {len(value)} characters"
    elif _FORBIDDEN.search(value):
        why = "it contains a path separator or a control character"
    elif value.startswith("."):
        why = "it starts with '.'"
    if why:
        raise ValueError(f"{prefix}parameter {shown(key)} = {shown(value, 60)} is not allowed "
                         f"({why}): must be {NAME_RULE}")
    return value


def name_component(name: object, fallback: str = "run") -> str:
    """Turn any text into one safe file-name component.

    Parameters
    ----------
    name : object
        The text (converted with ``str``).
    fallback : str
        Used when nothing is left (an empty name, only dots).

    Returns
    -------
    str
        Letters, digits, ``_``, ``.``, ``+`` and ``-`` only, no leading dot, at most
        :data:`COMPONENT_MAX_BYTES` UTF-8 bytes (a shortened name ends with 8 hex digits of
        its hash, so different long names stay different). A valid name (:func:`check_name`)
        made of those characters is returned unchanged.
    """
    text = str(name)
    s = _UNSAFE.sub("_", text).lstrip(".") or fallback
    raw = s.encode("utf-8")
    if len(raw) > COMPONENT_MAX_BYTES:
        tag = hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()[:8]
        s = raw[:COMPONENT_MAX_BYTES - 9].decode("utf-8", "ignore") + "-" + tag
    return s


def inside(folder: str | os.PathLike, *parts: str) -> Path:
    """Join file-name components under a folder; refuse any path that would leave it.

    Parameters
    ----------
    folder : path-like
        The folder the user chose (or the default).
    *parts : str
        File-name components (e.g. from :func:`name_component`); each must be a single
        component: not empty, not ``.`` or ``..``, without a separator.

    Returns
    -------
    pathlib.Path
        ``folder / part / ...``.

    Raises
    ------
    ValueError
        If a part is not a single component or the joined path resolves outside ``folder``.
    """
    base = Path(folder)
    for part in parts:
        if (not part or part in (".", "..") or "/" in part or "\\" in part or "\0" in part
                or os.path.isabs(part)):
            raise ValueError(f"file name {shown(part)} is not allowed: it would be written outside "
                             f"the folder {shown_path(base)}")
    p = base.joinpath(*parts)
    real_base = os.path.realpath(base)
    real = os.path.realpath(p)
    if os.path.commonpath([real_base, real]) != real_base:
        raise ValueError(f"file name {shown(os.path.join(*parts))} is not allowed: it resolves to "
                         f"{shown(real)}, outside the folder {shown_path(base)}")
    return p


def user_path(text: object, key: str) -> Path:
    """Check a path typed by the user (an argument such as ``--out`` or a file name).

    Parameters
    ----------
    text : object
        The path as given (str or path-like).
    key : str
        The argument, for the message (``"--out"``).

    Returns
    -------
    pathlib.Path

    Raises
    ------
    ValueError
        For an empty path, a NUL character or a component longer than
        :data:`FS_COMPONENT_MAX_BYTES` bytes.
    """
    s = os.fspath(text) if isinstance(text, os.PathLike) else text
    if not isinstance(s, str) or not s:
        raise ValueError(f"parameter {shown(key)} = {shown(s)} is not allowed: must be a "
                         "non-empty path")
    if "\0" in s:
        raise ValueError(f"parameter {shown(key)} = {shown(s)} is not allowed: a path cannot "
                         "contain a NUL character")
    for comp in Path(s).parts:
        n = len(comp.encode("utf-8", "surrogateescape"))
        if n > FS_COMPONENT_MAX_BYTES:
            raise ValueError(f"parameter {shown(key)} is not allowed: its component "
                             f"{shown(comp[:40])}... has {n} bytes, more than the "
                             f"{FS_COMPONENT_MAX_BYTES} a file system allows")
    n = len(os.path.abspath(s).encode("utf-8", "surrogateescape"))
    if n > FS_PATH_MAX_BYTES:
        raise ValueError(f"parameter {shown(key)} = {shown_path(s)} is not allowed: the path "
                         f"has {n} bytes (made absolute), more than the {FS_PATH_MAX_BYTES} "
                         "the system allows")
    return Path(s)


_KINDS = ((stat.S_ISFIFO, "a named pipe (FIFO)"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def _stat(p: Path, key: str) -> os.stat_result:
    """``os.stat`` of an input path, with one-line errors saying what is wrong with it."""
    try:
        return os.stat(p)
    except FileNotFoundError:
        if os.path.lexists(p):
            raise FileNotFoundError(f"{key} {shown_path(p)} is a symbolic link to a path that "
                                    "does not exist") from None
        raise FileNotFoundError(f"no {key} {shown_path(p)}: it does not exist") from None
    except OSError as exc:
        why = {errno.ELOOP: "it is a loop of symbolic links",
               errno.ENOTDIR: "a part of the path before its last component is a file, not a "
                              "folder",
               errno.EACCES: "no permission to look into one of its folders",
               errno.ENAMETOOLONG: "the path is too long for the system"}.get(
                   exc.errno, exc.strerror or type(exc).__name__)
        raise ValueError(f"{key} {shown_path(p)} cannot be read: {why}") from None


def input_file(text: object, key: str) -> Path:
    """Check a file the user gave to be read (a scenario, study or result file).

    Parameters
    ----------
    text : object
        The path as given (str or path-like).
    key : str
        What it is, for the message (``"scenario file"``).

    Returns
    -------
    pathlib.Path

    Raises
    ------
    FileNotFoundError
        If it does not exist (also a symbolic link to nothing).
    IsADirectoryError
        If it is a folder.
    PermissionError
        If it cannot be read.
    ValueError
        A path :func:`user_path` refuses; a FIFO, a device or a socket (reading one would
        block or never end); a loop of symbolic links. Each one line naming the path and what
        it is.
    """
    p = user_path(text, key)
    st = _stat(p, key)
    if stat.S_ISDIR(st.st_mode):
        raise IsADirectoryError(f"{key} {shown_path(p)} is a folder: give a file")
    if not stat.S_ISREG(st.st_mode):
        kind = next((k for test, k in _KINDS if test(st.st_mode)), "not a regular file")
        raise ValueError(f"{key} {shown_path(p)} is {kind}, not a regular file: give a file")
    if not os.access(p, os.R_OK):
        raise PermissionError(f"{key} {shown_path(p)} cannot be read: no read permission")
    return p


def input_folder(text: object, key: str) -> Path:
    """Check a folder the user gave to be read (a sweep's output folder).

    Parameters
    ----------
    text : object
        The path as given (str or path-like).
    key : str
        What it is, for the message (``"sweep folder"``).

    Returns
    -------
    pathlib.Path

    Raises
    ------
    FileNotFoundError
        If it does not exist.
    NotADirectoryError
        If it is a file (or anything else but a folder).
    ValueError
        A path :func:`user_path` refuses; a loop of symbolic links.
    """
    p = user_path(text, key)
    st = _stat(p, key)
    if not stat.S_ISDIR(st.st_mode):
        kind = next((k for test, k in _KINDS if test(st.st_mode)), "a file")
        raise NotADirectoryError(f"{key} {shown_path(p)} is {kind}, not a folder: give the "
                                 "folder")
    return p


def check_output_folder(folder: str | os.PathLike, key: str = "--out") -> Path:
    """Check, before any work, that a folder exists or can be created, and can be written.

    Nothing is created.

    Parameters
    ----------
    folder : path-like
        The output folder.
    key : str
        The argument it came from, for the message.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    ValueError
        If it (or a parent) is an existing file or a symbolic link that leads nowhere (a loop
        or a dangling link), or the nearest existing folder is not writable.
    """
    p = user_path(folder, key)
    probe = p
    while True:
        if probe.exists():
            break
        if os.path.lexists(probe):  # a symbolic link that leads nowhere
            try:
                os.stat(probe)
                what = "a symbolic link mmcsim cannot follow"
            except FileNotFoundError:
                what = "a symbolic link to a path that does not exist"
            except OSError as exc:
                what = ("a loop of symbolic links" if exc.errno == errno.ELOOP else
                        f"a symbolic link mmcsim cannot follow ({exc.strerror})")
            where = "is" if probe == p else f"lies under {shown_path(probe)}, which is"
            raise ValueError(f"output folder {shown_path(p)} ({key}) {where} {what}: choose "
                             "another folder")
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        what = "is an existing file" if probe == p else f"lies under the file {shown_path(probe)}"
        raise ValueError(f"output folder {shown_path(p)} ({key}) {what}: choose another folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ValueError(f"output folder {shown_path(p)} ({key}) cannot be written: no write "
                         f"permission in {shown_path(probe)}; choose another folder")
    return p
