"""Every file the package writes goes through here: checked before any work, written under a
temporary name and renamed, never through a link, and one line when the disk says no.

The rules (docs/outputs.md, "How files are written"):

* **What may be replaced.** An output path must be absent, a regular file, or a symbolic link
  to a regular file or to nothing (the link itself is replaced; its target is never written).
  A directory, a FIFO, a socket, a device node, a link to one of these or into ``/dev`` or
  ``/proc`` (``/proc/self/fd/1``: wherever stdout goes) is refused in one line
  (``check_output_file``), before any work and again just before the rename.
* **Streams named on purpose.** ``-``, ``/dev/stdout``, ``/dev/stderr``, ``/dev/null`` and
  ``/dev/fd/N`` (spelled so) are written into, never renamed over (``is_stream``).
* **Temp then rename.** A file is written to ``.NAME.XXXXXXXX.tmp`` in its own directory,
  flushed to disk and renamed onto its name (``os.replace``), so a reader sees the old file
  or the new one, never half of one; a hard link's other name keeps the old content. Several
  files that belong together (a run directory) are all written before the first is renamed
  (``atomic_group``).
* **Disk full, file-size limits, read-only file systems.** An ``OSError`` while writing is a
  ``ConfigError`` naming the file and the errno (``cannot write run/trajectory.npz: No space
  left on device (ENOSPC)``); the temporary file is removed and the old file kept. The command
  lines ignore SIGXFSZ (``ftf_mj.entry``), so ``ulimit -f`` gives EFBIG here instead of
  killing the process.
* **Append-only stores** (the suite's CSVs, ``append_bytes``): an incomplete last line (a
  writer killed mid-row) is dropped before appending (``repair_tail``), a write that fails
  is truncated back to the file's previous length, and a store that is a link is refused.
  ``read_csv`` reads one back as untrusted input (not UTF-8, an oversized field: one line).
* **One writer per directory** (``exclusive``): a ``flock`` on ``DIR/.lock``, released by the
  kernel however the process ends; a second writer refuses at once, naming the first.

Names that become one path component (a scenario's, a campaign's) are checked by
``check_name``. This module imports nothing of the package but its errors.
"""

from __future__ import annotations

import contextlib
import csv
import errno
import os
import re
import secrets
import shutil
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from ftf_mj.errors import ConfigError

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX: no locking
    fcntl = None

TEMP_SUFFIX = ".tmp"
LOCK_NAME = ".lock"
#: Longest name accepted as one path component (file systems allow 255 bytes; the stamp and
#: suffixes the package adds need the rest).
MAX_NAME_CHARS = 100
_STREAM = re.compile(r"-|/dev/std(out|err)|/dev/null|/dev/fd/\d+|/proc/self/fd/\d+")
_TEMPORARY = re.compile(r"\..*\.[0-9a-f]{8}\.tmp(\.[A-Za-z0-9]{1,7})?")


# -- names and paths ---------------------------------------------------------------------------


def check_name(name, what: str) -> str:
    """``name`` as one path component: a non-empty string of at most ``MAX_NAME_CHARS``
    printable characters, no ``/`` or ``\\``, not ``.`` or ``..``; ConfigError otherwise."""
    if not isinstance(name, str) or not name.strip():
        raise ConfigError(f"{what} must be a non-empty string, got {name!r}")
    if len(name) > MAX_NAME_CHARS:
        raise ConfigError(f"{what} is {len(name)} characters long; at most {MAX_NAME_CHARS} "
                          f"(it names a directory)")
    bad = next((c for c in name if c in "/\\" or not c.isprintable()), None)
    if bad is not None or name in (".", ".."):
        raise ConfigError(f"{what} must be one path component (no '/', '\\', control "
                          f"characters, '.' or '..'), got {name!r}")
    return name


def _path_text(path, flag: str, what: str) -> Path:
    text = os.fspath(path) if isinstance(path, os.PathLike) else path
    if not isinstance(text, str) or not text.strip():
        raise ConfigError(f"{flag}: an empty path is not {what}; give one")
    if "\0" in text:
        raise ConfigError(f"{flag}: the path {text!r} holds a NUL byte")
    return Path(text)


def is_stream(path) -> bool:
    """Whether ``path`` names a stream on purpose: ``-``, ``/dev/stdout``, ``/dev/stderr``,
    ``/dev/null`` (discard), ``/dev/fd/N`` or ``/proc/self/fd/N``, spelled so (a link to one
    elsewhere is not)."""
    return isinstance(path, (str, os.PathLike)) and bool(_STREAM.fullmatch(os.fspath(path)))


def stream_fd(path) -> int:
    """The file descriptor a stream name stands for (``-`` and ``/dev/stdout``: 1; -1 for
    ``/dev/null``, which is opened when written)."""
    text = os.fspath(path)
    if text == "/dev/null":
        return -1
    if text in ("-", "/dev/stdout"):
        return 1
    if text == "/dev/stderr":
        return 2
    return int(text.rsplit("/", 1)[1])


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"),
                       (stat.S_ISSOCK, "a socket"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device")):
        if test(mode):
            return name
    return "not a regular file"


def _lstat(path: Path, flag: str) -> os.stat_result | None:
    try:
        return os.lstat(path)
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise ConfigError(f"{flag} {path}: {exc.strerror or exc}") from None


def refuse_special(path: Path, flag: str) -> None:
    """ConfigError unless ``path`` is absent, a regular file, or a link to a regular file or
    to nothing (see the module docstring)."""
    st = _lstat(path, flag)
    if st is None or stat.S_ISREG(st.st_mode):
        return
    if stat.S_ISLNK(st.st_mode):
        link = os.readlink(path)
        if is_stream(link) or link.startswith(("/proc/", "/dev/")):
            raise ConfigError(f"{flag} {path} is a symbolic link to {link} (a stream or a "
                              f"device); refusing to replace it (name the stream itself)")
        try:
            target = os.stat(path)
        except OSError:
            return  # a link to nothing: replaced
        if stat.S_ISREG(target.st_mode):
            return  # replaced, never written through
        raise ConfigError(f"{flag} {path} is a symbolic link to {_kind(target.st_mode)}; "
                          f"refusing to replace it (give a file name)")
    if stat.S_ISDIR(st.st_mode):
        raise ConfigError(f"{flag} {path} is a directory; give a file name")
    raise ConfigError(f"{flag} {path} is {_kind(st.st_mode)}, not a regular file; refusing to "
                      f"replace it (give a file name, or - for standard output)")


def _exists(path: Path, flag: str) -> bool:
    return _lstat(path, flag) is not None


def _probe(directory: Path, flag: str, target: Path) -> None:
    """ConfigError unless a file can be created in ``directory`` (creates and removes one)."""
    try:
        tmp = reserve_temporary(directory / "probe")
    except OSError as exc:
        reason = exc.strerror or str(exc)
        where = "" if directory == target else f" ({directory})"
        raise ConfigError(f"{flag} {target}: cannot write into the directory{where}: "
                          f"{reason}") from None
    os.unlink(tmp)


def check_output_dir(path, flag: str = "--out") -> Path:
    """``path`` as a directory this process can write into (existing, or creatable: its
    nearest existing ancestor is a writable directory). Creates nothing."""
    path = _path_text(path, flag, "a directory")
    if _exists(path, flag):
        if not path.is_dir():
            st = os.lstat(path)
            what = ("a broken symbolic link" if stat.S_ISLNK(st.st_mode) else "a file"
                    if stat.S_ISREG(st.st_mode) else _kind(st.st_mode))
            raise ConfigError(f"{flag} {path} is {what}, not a directory")
        _probe(path, flag, path)
        return path
    ancestor = path.parent
    while not _exists(ancestor, flag):
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise ConfigError(f"{flag} {path}: {ancestor} is a file, not a directory")
    _probe(ancestor, flag, path)
    return path


def check_output_file(path, flag: str, *, stream: bool = True) -> Path:
    """``path`` as a file this process can create or replace (see the module docstring), or a
    stream named on purpose when ``stream``. Creates nothing."""
    path = _path_text(path, flag, "a file name")
    if is_stream(path):
        if not stream:
            raise ConfigError(f"{flag} {path}: this output cannot go to a stream; give a file "
                              f"name")
        try:
            if stream_fd(path) >= 0:
                os.fstat(stream_fd(path))
        except OSError:
            raise ConfigError(f"{flag} {path}: that stream is not open") from None
        return path
    refuse_special(path, flag)
    check_output_dir(path.parent, flag)
    return path


# -- writing -----------------------------------------------------------------------------------


def write_error(path, exc: OSError) -> ConfigError:
    """The one line for a failed write: the file, the reason and the errno's name."""
    name = errno.errorcode.get(exc.errno or 0)
    reason = exc.strerror or str(exc) or type(exc).__name__
    return ConfigError(f"cannot write {path}: {reason}" + (f" ({name})" if name else ""))


def is_temporary(path: Path) -> bool:
    """Whether ``path`` is one of this module's temporary files (``.NAME.XXXXXXXX.tmp``, or
    ``.NAME.XXXXXXXX.tmp.EXT`` keeping the target's extension)."""
    return bool(_TEMPORARY.fullmatch(Path(path).name))


def _suffix(path: Path) -> str:
    """The extension a temporary keeps, so that writers choosing a format by it (matplotlib,
    imageio) choose the target's."""
    return path.suffix if 1 < len(path.suffix) <= 8 and path.suffix[1:].isalnum() else ""


def reserve_temporary(path: Path) -> Path:
    """Create an empty, new temporary file next to ``path`` (mode 0o666 less the umask)."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
    stem = path.name[:MAX_NAME_CHARS]  # the temporary's name must fit where ``path``'s does
    while True:
        tmp = path.parent / f".{stem}.{secrets.token_hex(4)}{TEMP_SUFFIX}{_suffix(path)}"
        try:
            os.close(os.open(tmp, flags, 0o666))
            return tmp
        except FileExistsError:
            continue


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def _to_stream(path, tmp: Path) -> None:
    fd = stream_fd(path)
    if fd < 0:  # /dev/null: written into like any stream, never renamed over
        with open(os.devnull, "wb") as sink, open(tmp, "rb") as fh:
            shutil.copyfileobj(fh, sink)
        return
    with open(tmp, "rb") as fh:
        while chunk := fh.read(1 << 20):
            _write_all(fd, chunk)


@contextlib.contextmanager
def atomic_group(*paths, flag: str = "") -> Iterator[list[Path]]:
    """Temporary paths for ``paths``, for writers that open files by name. When the block
    ends without an exception every temporary is flushed to disk, then each is renamed onto
    its path in the order given (a stream is written into instead); otherwise, and on any
    error, they are removed and the paths keep what they held. An ``OSError`` becomes the
    one-line ``ConfigError`` of ``write_error``."""
    paths = [Path(p) for p in paths]
    temps: list[Path] = []
    scratch: list[str] = []
    current = paths[0] if paths else None
    try:
        try:
            for path in paths:
                current = path
                if is_stream(path):
                    scratch.append(tempfile.mkdtemp(prefix="ftf_mj-"))
                    temps.append(Path(scratch[-1]) / f"stream{TEMP_SUFFIX}{_suffix(path)}")
                    temps[-1].touch()
                    continue
                refuse_special(path, flag or "output")
                path.parent.mkdir(parents=True, exist_ok=True)
                temps.append(reserve_temporary(path))
            current = None
            yield list(temps)
            for path, tmp in zip(paths, temps):
                current = path
                if not is_stream(path):
                    _fsync(tmp)
            for path, tmp in zip(paths, temps):
                current = path
                if is_stream(path):
                    _to_stream(path, tmp)
                else:
                    refuse_special(path, flag or "output")  # still what was checked
                    os.replace(tmp, path)
        except BrokenPipeError:
            raise  # the reader of a stream went away: the command line ends quietly
        except OSError as exc:
            by_temp = {str(t): p for t, p in zip(temps, paths)}
            where = by_temp.get(str(exc.filename), current if current is not None else paths[0])
            raise write_error(where, exc) from None
    finally:
        for tmp in temps:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        for folder in scratch:
            shutil.rmtree(folder, ignore_errors=True)


@contextlib.contextmanager
def atomic_path(path, flag: str = "") -> Iterator[Path]:
    """A temporary path in ``path``'s directory for a writer that opens files by name; renamed
    onto ``path`` when the block ends without an exception, removed otherwise (see
    ``atomic_group``). The temporary keeps ``path``'s extension (``.x.png.1a2b3c4d.tmp.png``)."""
    if Path(path).is_dir() and not Path(path).is_symlink() and not is_stream(path):
        raise ConfigError(f"{path} is a directory; give a file name")
    with atomic_group(path, flag=flag) as (tmp,):
        yield tmp


@contextlib.contextmanager
def atomic_file(path, flag: str = "") -> Iterator[IO[bytes]]:
    """A binary file object whose content becomes ``path`` when the block ends (see
    ``atomic_path``)."""
    with atomic_path(path, flag) as tmp, open(tmp, "wb") as fh:
        yield fh


def atomic_write_bytes(path, data: bytes, flag: str = "") -> None:
    with atomic_file(path, flag) as fh:
        fh.write(data)


def write_text(path, text: str, flag: str = "") -> None:
    atomic_write_bytes(path, text.encode("utf-8"), flag)


# -- append-only stores --------------------------------------------------------------------------


def _store_stat(path: Path, flag: str) -> os.stat_result | None:
    st = _lstat(path, flag)
    if st is not None and not stat.S_ISREG(st.st_mode):
        what = "a symbolic link" if stat.S_ISLNK(st.st_mode) else _kind(st.st_mode)
        raise ConfigError(f"{flag} {path} is {what}; refusing to append through it (move it "
                          f"away or give another directory)")
    return st


def repair_tail(path, flag: str = "--out") -> bytes:
    """Drop an incomplete last line of the store ``path`` (one without its line break: a
    writer that was stopped mid-row) by rewriting the file without it; returns what was
    dropped (b"" when the file is complete or absent). A store with other names (hard links)
    is rewritten, never edited in place."""
    path = Path(path)
    st = _store_stat(path, flag)
    if st is None or st.st_size == 0:
        return b""
    try:
        with open(path, "rb") as fh:
            fh.seek(-1, os.SEEK_END)
            if fh.read(1) == b"\n":
                return b""
            fh.seek(0)
            data = fh.read()
    except OSError as exc:
        raise ConfigError(f"cannot read {path}: {exc.strerror or exc}") from None
    keep = data.rfind(b"\n") + 1
    atomic_write_bytes(path, data[:keep], flag)
    return data[keep:]


def read_csv(path, flag: str = "") -> tuple[list[str], list[dict]]:
    """(header, rows as dicts) of the CSV store ``path`` (``csv.DictReader``: a short row's
    missing fields are None); ConfigError naming the file and the line for text that is not
    UTF-8, a field beyond ``csv``'s limit or a file that cannot be read."""
    path = Path(path)
    _store_stat(path, flag or "store")
    line = 0
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(fh)
            rows = []
            for row in reader:
                line = reader.line_num
                rows.append(row)
            return list(reader.fieldnames or []), rows
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path} is not UTF-8 text (byte {exc.start}: {exc.reason}); not a "
                          f"file this program wrote") from None
    except csv.Error as exc:
        raise ConfigError(f"{path} line {line + 1}: {exc}; not a file this program wrote") \
            from None
    except OSError as exc:
        raise ConfigError(f"cannot read {path}: {exc.strerror or exc}") from None


def append_bytes(path, data: bytes, flag: str = "--out") -> None:
    """Append ``data`` (whole lines) to the store ``path``, created if absent. The write is
    flushed to disk; if it fails (disk full, file-size limit) the file is cut back to its
    previous length and the failure is the one line of ``write_error``. A store with other
    names (hard links) is first copied to a file of its own, so they keep their content."""
    path = Path(path)
    st = _store_stat(path, flag)
    if st is None:
        atomic_write_bytes(path, data, flag)
        return
    if st.st_nlink > 1:
        try:
            atomic_write_bytes(path, path.read_bytes(), flag)
        except OSError as exc:
            raise write_error(path, exc) from None
    try:
        fd = os.open(path, os.O_WRONLY | os.O_APPEND | getattr(os, "O_NOFOLLOW", 0))
    except OSError as exc:
        raise write_error(path, exc) from None
    try:
        size = os.fstat(fd).st_size
        try:
            _write_all(fd, data)
            os.fsync(fd)
        except OSError as exc:
            with contextlib.suppress(OSError):
                os.ftruncate(fd, size)
            raise write_error(path, exc) from None
    finally:
        os.close(fd)


# -- one writer per directory ----------------------------------------------------------------------


@contextlib.contextmanager
def exclusive(directory, who: str = "process"):
    """Hold the lock of ``directory`` (``DIR/.lock``) for the block; ConfigError naming the
    process that holds it when another ``who`` does. Where ``fcntl`` is missing, nothing is
    locked."""
    if fcntl is None:  # pragma: no cover - not POSIX: no locking
        yield
        return
    path = Path(directory) / LOCK_NAME
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o666)
    except OSError as exc:
        raise ConfigError(f"cannot create the lock file {path}: {exc.strerror or exc}") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
            raise ConfigError(f"another {who} (pid {holder}) is writing into {directory}; wait "
                              f"for it to finish, or choose another --out") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        os.close(fd)


__all__ = ["LOCK_NAME", "MAX_NAME_CHARS", "TEMP_SUFFIX", "append_bytes", "atomic_file",
           "atomic_group", "atomic_path", "atomic_write_bytes", "check_name",
           "check_output_dir", "check_output_file", "exclusive", "is_stream", "is_temporary",
           "read_csv",
           "refuse_special", "repair_tail", "reserve_temporary", "stream_fd", "write_error",
           "write_text"]
