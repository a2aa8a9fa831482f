"""The writable-directory check of every command-line tool that writes a directory (S38).

Lives here, in the package that imports nothing of the others, so that `analysis.report` and the
`srlvic` tools (`srlvic.run.cli`) share one definition (docs/decisions.md D-ARCH-4).
"""

from __future__ import annotations

import errno
import os
import tempfile


def check_writable_dir(path: str | os.PathLike, flag: str) -> None:
    """ValueError (one line, naming `flag`) unless `path` is a directory we can write in, or can
    be created as one.

    Probes with a real temp file in `path` or its nearest existing ancestor (permission bits do not
    tell for root, read-only mounts or sysfs); nothing is left behind.
    """
    full = os.path.abspath(path)
    if os.path.exists(full) and not os.path.isdir(full):
        raise ValueError(f"{flag}={path}: is a file, not a directory; give a directory "
                         "(it is created if missing)")
    probe = full
    while not os.path.exists(probe):
        probe = os.path.dirname(probe)
    if not os.path.isdir(probe):
        raise ValueError(f"{flag}={path}: {probe} is a file, not a directory; give another path")
    try:
        fd, tmp = tempfile.mkstemp(prefix=".srlvic-write-test-", dir=probe)
        os.close(fd)
        os.unlink(tmp)
    except OSError as e:
        why = "read-only file system" if e.errno == errno.EROFS else (
            e.strerror or type(e).__name__).lower()
        raise ValueError(f"{flag}={path}: cannot write in {probe} ({why}); choose a writable "
                         "directory") from None


def no_space(exc: BaseException | None) -> OSError | None:
    """The ENOSPC OSError in `exc` or its chain (torch and pandas wrap it), else None."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, OSError) and exc.errno == errno.ENOSPC:
            return exc
        exc = exc.__cause__ or exc.__context__
    return None


def free_bytes(path: str | os.PathLike) -> int | None:
    """Bytes free to this user on the disk of `path` (or its nearest existing ancestor)."""
    probe = os.path.abspath(path)
    while not os.path.exists(probe) and os.path.dirname(probe) != probe:
        probe = os.path.dirname(probe)
    try:
        st = os.statvfs(probe)
    except OSError:
        return None
    return st.f_bavail * st.f_frsize


def _mb(n: int) -> str:
    return f"{n / 2**20:.1f} MB"


def disk_full_line(path: str | os.PathLike, needed: int | None, free: int | None) -> str:
    """The one line of a full disk (D-REL-3): the file, what it needs, what to free."""
    where = f"no space left on device writing {path}"
    if needed is None:
        have = f" ({_mb(free)} free there)" if free is not None else ""
        return f"{where}{have}; free space on that disk and run the same command again"
    short = max(needed - (free or 0), 0) + 2**20  # and 1 MB for the records that follow
    return (f"{where}: it needs {_mb(needed)}, {_mb(free or 0)} free there; free at least "
            f"{_mb(short)} on that disk and run the same command again (the records written so "
            "far are intact, an interrupted trial resumes)")
