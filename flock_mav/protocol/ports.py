"""UDP ports of a simulated fleet: ArduPilot SITL's convention, defined once.

Vehicle i (0-based) serves its ground-station link on P + 10 i and its companion (onboard agent)
link on P + 10 i + 1, P = 5760 by default as ArduPilot SITL's instance i serves SERIAL0 on TCP
5760 + 10 i (ours are UDP); with telemetry perception a swarm link (the swarm radio's fixes for its
agent) on P + 10 i + 3. The simulator's control interface is TCP on P + 2. No vehicle binds 14550
(GCS_PORT), where QGroundControl and MAVProxy listen: `--out udp:127.0.0.1:14550` streams the whole
fleet there through one socket (sim_vehicle/gcs_out.py).
"""

from __future__ import annotations

DEFAULT_BASE_PORT = 5760
GCS_PORT = 14550
"""Where ground stations listen (QGroundControl binds 0.0.0.0:14550; `mavproxy.py --master udpin:0.0.0.0:14550`)."""
PORT_STRIDE = 10
GROUND_OFFSET = 0
COMPANION_OFFSET = 1
CONTROL_OFFSET = 2
SWARM_OFFSET = 3
LOCALHOST = "127.0.0.1"


def ground_port(base_port: int, index: int) -> int:
    """UDP port of vehicle `index`'s ground-station link."""
    return base_port + PORT_STRIDE * index + GROUND_OFFSET


def companion_port(base_port: int, index: int) -> int:
    """UDP port of vehicle `index`'s companion (onboard agent) link."""
    return base_port + PORT_STRIDE * index + COMPANION_OFFSET


def swarm_port(base_port: int, index: int) -> int:
    """UDP port of vehicle `index`'s swarm link (telemetry perception)."""
    return base_port + PORT_STRIDE * index + SWARM_OFFSET


def control_port(base_port: int) -> int:
    """TCP port of the simulator's control interface."""
    return base_port + CONTROL_OFFSET


def highest_port(base_port: int, count: int) -> int:
    """The highest port a fleet of `count` vehicles uses."""
    return max(companion_port(base_port, count - 1), control_port(base_port))
