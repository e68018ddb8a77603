"""MAVLink identities of the stack: system and component ids, defined once.

Vehicle i has system id i + 1 (ArduPilot's multi-vehicle convention). System ids are one byte and
255 is the ground station's, so beyond 254 vehicles ids repeat (i % 254 + 1): harmless on the
live links, which are one per vehicle, and told apart in the world's tlog by the component id.
"""

from __future__ import annotations

AUTOPILOT_COMPID = 1
"""MAV_COMP_ID_AUTOPILOT1: the simulated autopilot on both links."""
AGENT_COMPID = 191
"""MAV_COMP_ID_ONBOARD_COMPUTER: the onboard flocking agent."""
GCS_SYSID = 255
MAVSDK_GCS_SYSID = 245
"""MAVSDK's own system id as a ground station (the runner's): SYSID_MYGCS of a mission's vehicles."""
UNIQUE_SYSIDS = 254


def sysid(index: int) -> int:
    """System id of vehicle `index` (0-based)."""
    return index % UNIQUE_SYSIDS + 1


def vehicle_name(index: int) -> str:
    """A vehicle as users see it: its MAVLink system id first (what MAVProxy, QGroundControl and MAVSDK
    show), then the 0-based index mission files use."""
    return f"sysid {sysid(index)} (index {index})"


def truth_compid(index: int) -> int:
    """Component id vehicle `index`'s records carry in the world's ground-truth tlog."""
    return AUTOPILOT_COMPID + index // UNIQUE_SYSIDS


def truth_index(system_id: int, component_id: int = AUTOPILOT_COMPID) -> int:
    """Vehicle index of a ground-truth tlog record (inverse of sysid and truth_compid)."""
    return (component_id - AUTOPILOT_COMPID) * UNIQUE_SYSIDS + system_id - 1
