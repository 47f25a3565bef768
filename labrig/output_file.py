"""Writing a file labrig produces: where it may write, and the one atomic write.

Every file labrig writes outside a session's HDF5 (CSV exports, campaign and study reports,
figures, the model-result cache) goes through `write_atomic`: the content goes to a
temporary file beside the target and is renamed over it when complete, so an error never
leaves half a file and a reader never sees one.

What may be written to (`writable_target`): a regular file, which is replaced whole, or a
new name in an existing folder. Anything else is refused before a byte is written: a
folder, a device (`/dev/full`, `/dev/null`), a FIFO, a socket. The rename would otherwise
replace the device node or FIFO with a regular file (as root), or write into it. A target
that is a symbolic link is *followed*: the file it points to is replaced and the link
stays a link (a link to a device or a folder is refused like the device or folder). A
read-only folder, a full disk or a quota is one line naming the file and the system's
reason (`OutputError`, exit 2), never a traceback.
"""

from __future__ import annotations

import contextlib
import errno
import os
import stat
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

from labrig.models.errors import ConfigError

#: What the system says when a file cannot be written there: the target's problem, said in
#: one line. Other OSErrors (reading an input while writing, say) are not the target's.
WRITE_ERRNOS = frozenset(
    {
        errno.EACCES,
        errno.EPERM,
        errno.EROFS,
        errno.ENOSPC,
        errno.EDQUOT,
        errno.EFBIG,
        errno.EIO,
        errno.EISDIR,
        errno.ENOTDIR,
        errno.ENAMETOOLONG,
    }
)

_KINDS = (
    (stat.S_ISDIR, "a folder"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISSOCK, "a socket"),
)


class OutputError(ConfigError):
    """A file cannot be written where asked (the message names it and why): exit 2."""


def kind_of(mode: int) -> str:
    """What a file of this `st_mode` is, in words ("a folder", "a FIFO (named pipe)")."""
    for test, name in _KINDS:
        if test(mode):
            return name
    return "a regular file" if stat.S_ISREG(mode) else "not a regular file"


def writable_target(path: str | Path) -> Path:
    """The file to write for `path`: `path` itself, or the file its symbolic link points to.

    Refuses (OutputError) anything but a regular file or a new name in an existing folder.
    """
    path = Path(path)
    target = Path(os.path.realpath(path)) if path.is_symlink() else path
    shown = path if target == path else f"{path} (a link to {target})"
    try:
        info = os.stat(target)
    except FileNotFoundError:
        folder = target.parent if str(target.parent) else Path(".")
        if not folder.is_dir():
            raise OutputError(f"{shown}: the folder {folder} does not exist") from None
        return target
    except OSError as exc:
        raise OutputError(f"{shown}: cannot write there ({exc.strerror or exc})") from None
    if not stat.S_ISREG(info.st_mode):
        raise OutputError(
            f"{shown}: is {kind_of(info.st_mode)}; labrig writes only a regular file or a new "
            "name (it never writes into or replaces anything else)"
        )
    return target


def write_error(path: Path, exc: OSError) -> OutputError:
    """The one line for a write the system refused."""
    return OutputError(f"{path}: cannot write ({exc.strerror or exc})")


def write_atomic(
    path: str | Path,
    write: Callable[[IO[Any]], None],
    *,
    binary: bool = False,
) -> Path:
    """Write through `write` into a temporary file beside the target, then rename it there.

    The target is checked first (`writable_target`); a replaced file keeps its permission
    bits, a new one gets the usual ones (0666 less the umask). Returns the file written.
    """
    path = Path(path)
    target = writable_target(path)
    folder = target.parent if str(target.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise write_error(path, exc) from None
    try:
        mode = "wb" if binary else "w"
        options: dict[str, Any] = {} if binary else {"newline": "", "encoding": "utf-8"}
        with os.fdopen(fd, mode, **options) as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, _mode_for(target))
        writable_target(target)  # it is still a regular file or absent (not swapped meanwhile)
        os.replace(tmp, target)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError) and exc.errno in WRITE_ERRNOS:
            raise write_error(path, exc) from None
        raise
    return target


def write_text(path: str | Path, text: str) -> Path:
    """`text` (UTF-8) as the whole file at `path`, atomically."""
    return write_atomic(path, lambda fh: fh.write(text))


def save_figure(figure: Any, path: str | Path, **savefig: Any) -> Path:
    """A matplotlib figure as the whole file at `path`, atomically (its format from the
    suffix)."""
    fmt = Path(path).suffix.lstrip(".") or "png"
    return write_atomic(path, lambda fh: figure.savefig(fh, format=fmt, **savefig), binary=True)


def _mode_for(target: Path) -> int:
    try:
        return stat.S_IMODE(os.stat(target).st_mode)
    except FileNotFoundError:
        return 0o666 & ~_umask()


def _umask() -> int:
    """The process's umask, read without changing it where the system tells (Linux);
    elsewhere set and restored at once."""
    with contextlib.suppress(OSError, ValueError, StopIteration):
        with open("/proc/self/status", encoding="ascii") as fh:
            line = next(line for line in fh if line.startswith("Umask:"))
        return int(line.split()[1], 8)
    umask = os.umask(0o022)
    os.umask(umask)
    return umask


def make_folder(path: str | Path) -> Path:
    """A folder to write files into: made (with its parents) unless it exists as one."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise OutputError(f"{path}: is not a folder (something else has that name)") from None
    except OSError as exc:
        raise OutputError(f"{path}: cannot make the folder ({exc.strerror or exc})") from None
    return path
