"""Writing files so that a reader never sees half of one: the one atomic writer every robocap file goes through.

A file is written into a temporary sibling, flushed to disk and moved over the target with `os.replace`; a directory
(a dataset, a model bundle, a bag) is built in a temporary sibling directory and swapped in by `replace_directory`.
An interrupted write leaves the old file or directory (or none), and at most a hidden temporary.
"""

import contextlib
import ctypes
import errno
import hashlib
import os
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any, Final

from robocap_msgs_py.jsonable import NanPolicy, json_text

_AT_FDCWD: Final[int] = -100
_RENAME_EXCHANGE: Final[int] = 2


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes, mode: int = 0o644) -> None:
    """Write `data` to `path` through a temporary sibling, fsync and os.replace (parents are created)."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.tmp-", dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """`atomic_write_bytes` of UTF-8 text."""
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | os.PathLike[str], data: Any, *, indent: int | None = 2,
                      nan: NanPolicy = "null") -> None:
    """Key-sorted JSON of `data` (robocap_msgs_py.jsonable: non-finite floats become null by default)."""
    atomic_write_text(path, json_text(data, indent=indent, nan=nan))


def atomic_save_figure(fig: Any, path: str | os.PathLike[str], dpi: int = 110) -> None:
    """A matplotlib figure as PNG, written atomically and closed (no timestamp in the file: same plot, same bytes)."""
    import io

    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight", metadata={"Software": None})
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


def writable_directory_problem(path: str | os.PathLike[str]) -> str | None:
    """Why a directory could not later be created or written at `path` (a file there, no write permission in the
    nearest existing folder), or None if it can; checked before long work so that the work is not lost."""
    dest = Path(path).expanduser().absolute()
    if dest.is_symlink() or (dest.exists() and not dest.is_dir()):
        return "exists and is not a directory"
    probe = dest
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        return f"cannot be created: {probe} is not a directory"
    try:  # a real try (os.access says yes to root even on read-only or virtual file systems)
        os.rmdir(tempfile.mkdtemp(prefix=".robocap-write-check-", dir=probe))
    except OSError as exc:
        return f"cannot be written: creating a folder in {probe} failed ({exc.strerror or exc})"
    return None


def sha256_bytes(data: bytes) -> str:
    """Hex sha256 of `data`."""
    return hashlib.sha256(data).hexdigest()


def sha256_file(path: str | os.PathLike[str]) -> str:
    """Hex sha256 of a file, read in 1 MiB chunks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def fsync_directory(path: str | os.PathLike[str]) -> None:
    """Flush a directory's entries to disk (best effort: not every file system allows it)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _exchange(a: Path, b: Path) -> bool:
    """Atomically swap two directory entries (Linux renameat2 RENAME_EXCHANGE); False where unsupported."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    fn.restype = ctypes.c_int
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EXDEV):
        return False
    raise OSError(err, os.strerror(err), str(b))


def temporary_sibling_directory(dest: str | os.PathLike[str], tag: str = "tmp") -> Path:
    """A new hidden directory next to `dest` (`.NAME.TAG-xxxx`), in which a directory is built before it is swapped
    in with `replace_directory`."""
    target = Path(dest)
    return Path(tempfile.mkdtemp(prefix=f".{target.name}.{tag}-", dir=target.parent))


def replace_directory(tmp: str | os.PathLike[str], dest: str | os.PathLike[str]) -> None:
    """Move the finished directory `tmp` to `dest`, replacing what is there: in one atomic exchange on Linux
    (renameat2); elsewhere the old one is first renamed aside, so `dest` is briefly absent but never half-written."""
    tmp, dest = Path(tmp), Path(dest)
    fsync_directory(tmp)
    if not dest.exists() and not dest.is_symlink():
        os.replace(tmp, dest)
    elif _exchange(tmp, dest):
        shutil.rmtree(tmp)  # now holds the old directory
    else:
        aside = temporary_sibling_directory(dest, "old")
        aside.rmdir()
        os.replace(dest, aside)
        os.replace(tmp, dest)
        shutil.rmtree(aside, ignore_errors=True)
    fsync_directory(dest.parent)
