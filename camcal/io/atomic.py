"""The one writer of every file camcal produces: atomic, through symlinks, never over a device.

- A regular file (or a new one) is written to a temporary file in the destination's folder and
  renamed onto it, so a reader never sees half a file and a failed write leaves nothing behind.
- A symlink is followed: the rename goes onto the file it points to, so the link stays a link
  and its target gets the new content (``-o link.yaml`` updates ``cfg/cam.yaml``).
- A device, FIFO, terminal or anything else that is not a regular file is never replaced: it is
  written directly (``-o /dev/stdout``, ``-o /dev/null``, a named pipe). So is anything reached
  through ``/dev`` or ``/proc`` (``/dev/fd/N``, ``/proc/self/fd/N``: an open file of a process).
- ``"-"`` (and any path that is this process's standard output) goes to standard output.
- New files get the mode a plain ``open()`` gives, ``0o666`` minus the umask; a replaced file
  keeps its mode (and, where permitted, its owner). A read-only file is not replaced.
"""

from __future__ import annotations

import contextlib
import errno
import os
import stat
import sys
from pathlib import Path

from camcal.errors import InputError

__all__ = ["STDOUT", "atomic_write_bytes", "atomic_write_text", "is_stdout"]

#: The path that means standard output.
STDOUT = "-"
_SPECIAL_ROOTS = ("/dev/", "/proc/")
_MAX_LINKS = 40  # as the kernel's ELOOP limit


def is_stdout(path: str | os.PathLike | None) -> bool:
    """Whether ``path`` is ``"-"`` (standard output)."""
    return path is not None and os.fspath(path) == STDOUT


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path``; see the module docstring for what happens to links, devices
    and ``"-"``.

    Parameters
    ----------
    path : str or PathLike
        ``"-"`` is standard output.
    data : bytes

    Returns
    -------
    Path
        ``path`` as given.

    Raises
    ------
    InputError
        ``path`` is a folder, its folder does not exist, it (or its folder) is not writable,
        or a symlink loop; the message names the path and the fix. Nothing is written.
    """
    if is_stdout(path):
        _write_stdout(data)
        return Path(STDOUT)
    given = Path(path)
    try:
        st = os.stat(given)  # follows symlinks
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise _cannot(given, exc) from None
    if st is not None and stat.S_ISDIR(st.st_mode):
        raise InputError(f"cannot write {given}: it is a folder; give a file name")
    if st is not None and _same_file(st, sys.stdout):
        _write_stdout(data)
        return given
    target, special = _resolve(given)
    if special or (st is not None and not stat.S_ISREG(st.st_mode)):
        _write_in_place(given, data)
        return given
    _replace(given, target, st, data)
    return given


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path``; see :func:`atomic_write_bytes`."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def _cannot(path: Path, exc: OSError) -> InputError:
    return InputError(
        f"cannot write {path}: {exc.strerror or exc}; choose a writable output path"
    )


def _same_file(st: os.stat_result, stream) -> bool:
    try:
        other = os.fstat(stream.fileno())
    except (AttributeError, OSError, ValueError):  # no real file behind the stream (captured)
        return False
    return (st.st_dev, st.st_ino) == (other.st_dev, other.st_ino)


def _write_stdout(data: bytes) -> None:
    out = sys.stdout
    buf = getattr(out, "buffer", None)
    out.flush()
    if buf is not None:
        buf.write(data)
        buf.flush()
    else:
        out.write(data.decode("utf-8"))
        out.flush()


def _resolve(path: Path) -> tuple[Path, bool]:
    """The file ``path`` names once every symlink is followed, and whether the chain passes
    through ``/dev`` or ``/proc`` (where a link is a handle on an open file, not a name)."""
    p = Path(os.path.abspath(path))
    special = False
    for _ in range(_MAX_LINKS):
        special |= str(p).startswith(_SPECIAL_ROOTS)
        if not p.is_symlink():
            break
        p = Path(os.path.abspath(os.path.join(p.parent, os.readlink(p))))
    else:
        raise InputError(f"cannot write {path}: too many levels of symbolic links")
    real = Path(os.path.realpath(p))
    special |= str(real).startswith(_SPECIAL_ROOTS)
    return real, special


def _write_in_place(path: Path, data: bytes) -> None:
    """Write straight into a device, FIFO or open-file handle (no temporary, no rename)."""
    try:
        st = os.stat(path)
        regular = stat.S_ISREG(st.st_mode)
    except FileNotFoundError:
        regular = True
    except OSError as exc:
        raise _cannot(path, exc) from None
    flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if regular else 0)
    try:
        fd = os.open(path, flags, 0o666)
    except OSError as exc:
        raise _cannot(path, exc) from None
    try:
        view = memoryview(data)
        while view:
            n = os.write(fd, view)
            view = view[n:]
    except OSError as exc:
        raise _cannot(path, exc) from None
    finally:
        os.close(fd)


def _replace(given: Path, target: Path, st: os.stat_result | None, data: bytes) -> None:
    folder = target.parent
    if not folder.is_dir():
        shown = folder if target == Path(os.path.abspath(given)) else f"{folder} (of {target})"
        raise InputError(f"cannot write {given}: folder {shown} does not exist; create it first")
    if st is not None and not os.access(target, os.W_OK):
        raise InputError(
            f"cannot write {given}: {target} is read-only; make it writable or choose another "
            "output path"
        )
    tmp, fd = _temporary(given, folder, target.name)
    try:
        if st is not None:
            # replacing a file keeps its permissions and, where allowed, its owner
            os.fchmod(fd, stat.S_IMODE(st.st_mode))
            if hasattr(os, "fchown") and (st.st_uid, st.st_gid) != (os.geteuid(), os.getegid()):
                with contextlib.suppress(OSError):
                    os.fchown(fd, st.st_uid, st.st_gid)
        with os.fdopen(fd, "wb") as fh:
            fd = -1
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except OSError as exc:
        _cleanup(tmp, fd)
        raise _cannot(given, exc) from None
    except BaseException:
        _cleanup(tmp, fd)
        raise


def _temporary(given: Path, folder: Path, name: str) -> tuple[Path, int]:
    """A new hidden file beside the target, created with mode ``0o666`` so that the kernel
    applies the umask exactly as for a plain ``open()``."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0)
    for _ in range(100):
        # os.urandom, not secrets: the name needs no more, and secrets imports hashlib and hmac
        tmp = folder / f".{name}.{os.urandom(4).hex()}.tmp"
        try:
            return tmp, os.open(tmp, flags, 0o666)
        except FileExistsError:
            continue
        except OSError as exc:
            raise _cannot(given, exc) from None
    raise _cannot(given, OSError(errno.EEXIST, "cannot create a temporary file"))


def _cleanup(tmp: Path, fd: int) -> None:
    if fd >= 0:
        with contextlib.suppress(OSError):
            os.close(fd)
    with contextlib.suppress(FileNotFoundError):
        os.unlink(tmp)
