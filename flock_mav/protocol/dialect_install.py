"""Our dialect as a pymavlink dialect, so pymavlink's own tools (mavlogdump.py, mavloss.py,
mavflightmodes.py ...) decode FLOCK_* messages in our logs: `flock-mav dialect --install`.

It writes into the installed pymavlink's `dialects/` (inside the project's .venv with `make`):
`v20/flockmav.py` (the committed generated module) and `v20/flockmav.xml`, and `v10/flockmav.py`,
a shim that is the MAVLink 2 module (our ids are above 255, which MAVLink 1 cannot carry; a
MAVLink 2 parser reads MAVLink 1 frames too), so `--dialect flockmav` or `MAVLINK_DIALECT=flockmav`
works with or without MAVLINK20 set. Nothing of the project imports these copies.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from flock_mav.protocol.dialect import DIALECT_NAME
from flock_mav.protocol.generate import DIALECT_XML, GENERATED

V10_SHIM = f'''"""flock-mav's dialect for MAVLink 1 callers: the MAVLink 2 module (from `flock-mav dialect`)."""
import sys

from pymavlink.dialects.v20 import {DIALECT_NAME} as _module

sys.modules[__name__] = _module
'''


def pymavlink_dialects() -> Path:
    """The installed pymavlink's `dialects` directory."""
    import pymavlink.dialects

    return Path(pymavlink.dialects.__file__).resolve().parent


def installed_files(dialects: Path) -> list[Path]:
    """The files `install` writes under `dialects`."""
    return [dialects / "v20" / f"{DIALECT_NAME}.py", dialects / "v20" / f"{DIALECT_NAME}.xml",
            dialects / "v10" / f"{DIALECT_NAME}.py"]


def install(dialects: Path | None = None) -> list[Path]:
    """Write our dialect into pymavlink's `dialects` directory (default: the installed one); returns the files."""
    dialects = pymavlink_dialects() if dialects is None else dialects
    for sub in ("v20", "v10"):
        if not (dialects / sub).is_dir():
            raise FileNotFoundError(f"{dialects / sub}: not a pymavlink dialects directory")
    py20, xml20, py10 = installed_files(dialects)
    shutil.copyfile(GENERATED, py20)
    shutil.copyfile(DIALECT_XML, xml20)
    py10.write_text(V10_SHIM, encoding="utf-8")
    return [py20, xml20, py10]


def uninstall(dialects: Path | None = None) -> list[Path]:
    """Remove what `install` wrote; returns the files removed."""
    dialects = pymavlink_dialects() if dialects is None else dialects
    removed = []
    for f in installed_files(dialects):
        if f.exists():
            f.unlink()
            removed.append(f)
    return removed


def is_current(dialects: Path | None = None) -> bool:
    """Whether the installed copy is there and matches the committed module."""
    dialects = pymavlink_dialects() if dialects is None else dialects
    py20 = installed_files(dialects)[0]
    return py20.exists() and py20.read_bytes() == GENERATED.read_bytes()
