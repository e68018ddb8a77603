"""Typed reading of the project's TOML files (missions, sweeps): every error names the file, the
dotted field and the rule, through the caller's own error class."""

from __future__ import annotations

import errno
import math
import os
import stat
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from flock_mav.errors import FlockMavError


class FileFieldError(FlockMavError, ValueError):
    """A file breaks a rule: `file: field: rule`."""

    def __init__(self, file: str, fieldname: str, rule: str) -> None:
        self.file, self.field, self.rule = file, fieldname, rule
        super().__init__(f"{file}: {fieldname}: {rule}")


MISSING = "does not exist"
"""read_toml's rule for a file that is not there."""
MAX_FILE_BYTES = 16 * 1024 * 1024
"""The largest mission or sweep file read; anything bigger (or endless, like /dev/zero) is refused."""


def read_toml(path: str | Path, error: type[FileFieldError] = FileFieldError) -> dict[str, Any]:
    """The TOML document in file `path`; a missing, unreadable, binary, non-UTF-8 or invalid file
    raises `error` naming the path and the reason (field "(file)" or "(syntax)")."""
    file = str(path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)  # a FIFO with no writer would block the open
        with open(fd, "rb") as f:
            if stat.S_ISFIFO(os.fstat(fd).st_mode):
                raise error(file, "(file)", "is a pipe (FIFO), not a file")
            data = f.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise error(file, "(file)", MISSING) from None
    except IsADirectoryError:
        raise error(file, "(file)", "is a folder, not a file") from None
    except OSError as exc:
        hint = " (check its permissions)" if exc.errno in (errno.EACCES, errno.EPERM) else ""
        raise error(file, "(file)", f"cannot be read: {exc.strerror or exc}{hint}") from None
    if len(data) > MAX_FILE_BYTES:
        raise error(file, "(file)", f"is larger than {MAX_FILE_BYTES // (1024 * 1024)} MiB: not a TOML file")
    if b"\0" in data:
        raise error(file, "(file)", f"is a binary file, not TOML text (NUL byte at offset {data.index(0)})")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1
        raise error(file, "(file)", f"is not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start}, "
                    f"line {line}); TOML files are UTF-8") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(file, "(syntax)", f"not valid TOML: {exc}") from None


class TableReader:
    """Typed access to one TOML table, with errors that name the file and the dotted field."""

    def __init__(self, file: str, table: Mapping[str, Any], prefix: str = "",
                 error: type[FileFieldError] = FileFieldError) -> None:
        self.file, self.table, self.prefix, self.error = file, table, prefix, error
        self.used: set[str] = set()

    def _name(self, key: str) -> str:
        return f"{self.prefix}{key}"

    def fail(self, key: str, rule: str) -> FileFieldError:
        return self.error(self.file, self._name(key), rule)

    def _typo_of(self, key: str) -> FileFieldError | None:
        """A missing required field spelt wrong (`duraton_s`) is that unknown field, as other typos are."""
        import difflib

        close = difflib.get_close_matches(key, [k for k in self.table if k not in self.used], n=1, cutoff=0.8)
        return self.fail(close[0], f"unknown field (did you mean {key}?)") if close else None

    def get(self, key: str, kind: type | tuple[type, ...], default: Any = ..., rule: str | None = None) -> Any:
        self.used.add(key)
        if key not in self.table:
            if default is ...:
                raise self._typo_of(key) or self.fail(key, "is required")
            return default
        value = self.table[key]
        kinds = kind if isinstance(kind, tuple) else (kind,)
        if float in kinds and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, kinds) or (isinstance(value, bool) and bool not in kinds):
            names = " or ".join(k.__name__ for k in kinds)
            raise self.fail(key, rule or f"must be {names}, got {type(value).__name__} {value!r}")
        if isinstance(value, float) and not math.isfinite(value):
            raise self.fail(key, "must be finite")
        return value

    def number(self, key: str, default: Any = ..., *, gt: float | None = None, ge: float | None = None,
               le: float | None = None) -> Any:
        given = key in self.table
        value = self.get(key, float, default)
        if not given:
            return value
        if gt is not None and not value > gt:
            raise self.fail(key, f"must be > {gt:g} (got {value:g})")
        if ge is not None and not value >= ge:
            raise self.fail(key, f"must be >= {ge:g} (got {value:g})")
        if le is not None and not value <= le:
            raise self.fail(key, f"must be <= {le:g} (got {value:g})")
        return value

    def integer(self, key: str, default: Any = ..., *, ge: int | None = None) -> Any:
        given = key in self.table
        value = self.get(key, int, default)
        if given and ge is not None and value < ge:
            raise self.fail(key, f"must be >= {ge} (got {value})")
        return value

    def choice(self, key: str, choices: tuple[str, ...], default: Any = ...) -> Any:
        given = key in self.table
        value = self.get(key, str, default)
        if given and value not in choices:
            raise self.fail(key, f"must be one of {', '.join(choices)} (got {value!r})")
        return value

    def points(self, key: str) -> tuple[tuple[float, float], ...]:
        value = self.get(key, list, [])
        out = []
        for i, p in enumerate(value):
            if (not isinstance(p, list) or len(p) != 2
                    or not all(isinstance(c, int | float) and not isinstance(c, bool) and math.isfinite(c)
                               for c in p)):
                raise self.error(self.file, f"{self._name(key)}[{i}]", "must be [east_m, north_m]")
            out.append((float(p[0]), float(p[1])))
        return tuple(out)

    def positive(self, key: str, default: Any = ...) -> Any:
        return self.number(key, default, gt=0)

    def strings(self, key: str, default: tuple[str, ...]) -> tuple[str, ...]:
        value = self.get(key, list, list(default))
        if not all(isinstance(v, str) for v in value):
            raise self.fail(key, "must be a list of strings")
        return tuple(value)

    def table_of(self, key: str) -> TableReader:
        value = self.get(key, dict, {})
        return TableReader(self.file, value, f"{self._name(key)}.", self.error)

    def done(self) -> None:
        unknown = sorted(set(self.table) - self.used)
        if unknown:
            raise self.fail(unknown[0], "unknown field")
