"""Ordinary faults of the machine, not of tram or of the input (a read-only database, a full
disk, a folder that cannot be made), as one line that names the problem and the fix."""

from __future__ import annotations

import errno

from sqlalchemy.engine import make_url
from sqlalchemy.exc import ArgumentError, DatabaseError

from tram.errors import StoreError

_FREE_SPACE = (
    "free space there and rerun the same command: finished jobs are kept, unfinished ones resume"
)


def shown_url(url: str) -> str:
    """A database URL as tram prints it: a server's password hidden (***)."""
    try:
        parsed = make_url(url)
    except (ArgumentError, ValueError):
        return url
    return parsed.render_as_string(hide_password=True) if parsed.password else url


def one_line(message: object) -> str:
    """A driver's message on one line (psycopg's span several)."""
    return " ".join(str(message).split())


def fault_error(exc: BaseException, url: str) -> StoreError | None:
    """The one-line error for `exc` when it is such a fault; None for anything else."""
    url = shown_url(url)
    if isinstance(exc, DatabaseError):
        text = str(exc.orig).lower()
        if "readonly" in text or "read-only" in text:
            return StoreError(
                f"database {url} is read-only ({one_line(exc.orig)})",
                "make the file and its folder writable for this user, or pass --db a writable copy",
            )
        if "disk is full" in text or "no space left" in text:
            return StoreError(f"the disk that holds database {url} is full", _FREE_SPACE)
        if "unable to open database file" in text:
            return StoreError(
                f"cannot open database {url} ({one_line(exc.orig)})",
                "check that the file and its folder exist and that this user may read and "
                "write them",
            )
        return None
    if isinstance(exc, OSError) and exc.errno is not None:
        where = exc.filename or "a file"
        if exc.errno == errno.ENOSPC:
            return StoreError(f"no space left on the device writing {where}", _FREE_SPACE)
        if exc.errno in (errno.EROFS, errno.EACCES, errno.EPERM):
            return StoreError(
                f"cannot write {where}: {exc.strerror}",
                "make it writable for this user, or pass --db / TRAM_ARTIFACTS of a writable place",
            )
    return None
