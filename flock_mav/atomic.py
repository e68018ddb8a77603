"""Atomic file writes: a reader (or a crash, or a full disk) finds the old file or the whole new one,
never half of one, and no temporary file is left behind.

The new content goes to a temporary file in the same folder (so the rename cannot cross file systems),
is flushed and fsynced, then `os.replace`d over the target; on any error the temporary file is removed
and the target is untouched.
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

TMP_SUFFIX = ".tmp"


@contextlib.contextmanager
def atomic_write(path: str | Path, *, newline: str | None = None) -> Iterator[IO[str]]:
    """A text file (UTF-8) to write in a with-block; it replaces `path` only if the block ends without
    an exception."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}{TMP_SUFFIX}")
    # O_EXCL: a name nobody else holds; 0o666: the umask's usual permissions, as a plain open() gives
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with open(fd, "w", encoding="utf-8", newline=newline) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    _fsync_folder(path.parent)


def write_text_atomic(path: str | Path, text: str) -> None:
    """Replace `path` with `text` atomically."""
    with atomic_write(path) as f:
        f.write(text)


def write_json_atomic(path: str | Path, doc: Any, **dumps: Any) -> None:
    """Replace `path` with `doc` as JSON atomically (`dumps`: json.dump's options; default=str unless given)."""
    with atomic_write(path) as f:
        json.dump(doc, f, **{"default": str, **dumps})


def _fsync_folder(folder: Path) -> None:
    """Make the rename itself durable (not every file system lets a folder be opened or fsynced)."""
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
