"""A run's secrets: the mission's signing key and the control token, made in the run folder, owner-only.

The runner signs every companion link with the key (agents and vehicles), leaves the ground links
unsigned (MAVSDK 4 cannot sign) but pinned to its one MAVSDK station, turns SYSID_ENFORCE on with
SYSID_MYGCS = MAVSDK's system id, and authenticates every control request with the token. The
secrets are passed as file paths, never on a command line or in a log (docs/security.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from flock_mav.protocol.identity import MAVSDK_GCS_SYSID
from flock_mav.protocol.link_security import read_secret, write_key

SIGNING_KEY_FILE = "signing.key"
CONTROL_TOKEN_FILE = "control.token"


@dataclass(frozen=True)
class RunSecrets:
    """Where a run's key and token are, and the token itself (for the runner's control client)."""

    key_file: Path
    token_file: Path
    token: str

    def sim_args(self) -> list[str]:
        """The simulator's security flags."""
        return ["--signing-key", str(self.key_file), "--unsigned-ground", "--sysid-enforce",
                "--sysid-mygcs", str(MAVSDK_GCS_SYSID), "--control-token", str(self.token_file)]

    def agent_args(self) -> list[str]:
        """An agent's security flags."""
        return ["--signing-key", str(self.key_file)]


def make_secrets(run_dir: Path) -> RunSecrets:
    """A new key and token in `run_dir` (mode 600, created so from the start; an existing one is refused)."""
    key = write_key(run_dir / SIGNING_KEY_FILE)
    token_file = write_key(run_dir / CONTROL_TOKEN_FILE)
    return RunSecrets(key, token_file, read_secret(token_file, "control token"))
