"""The autopilot's state machine as tables: flight modes, and life-cycle transitions on events.

`MODES` says what each supported ArduCopter mode allows; `TRANSITIONS` maps (phase, event) to the
next phase. Anything not in `TRANSITIONS` is refused. The actions on entering a phase live in
autopilot.py; which transitions exist lives only here.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from flock_mav.protocol.modes import CopterMode
from sim_vehicle.state import Phase


@dataclass(frozen=True)
class ModeSpec:
    """armable: arming allowed in this mode; guided: obeys setpoints; entry: what it does in the air."""

    armable: bool
    guided: bool
    entry: str


HOLD = "hold"
"""Stop at the stopping point and hold position and altitude (no pilot input exists here)."""
BRAKE = "brake"
"""Stop as hard as the lean limit allows, then hold."""
LAND = "land"
RTL = "rtl"
AUTO = "auto"
"""Fly the stored mission (sim_vehicle/auto_mission.py)."""

MODES: dict[CopterMode, ModeSpec] = {
    CopterMode.STABILIZE: ModeSpec(armable=True, guided=False, entry=HOLD),
    CopterMode.ALT_HOLD: ModeSpec(armable=True, guided=False, entry=HOLD),
    CopterMode.GUIDED: ModeSpec(armable=True, guided=True, entry=HOLD),
    CopterMode.LOITER: ModeSpec(armable=True, guided=False, entry=HOLD),
    CopterMode.POSHOLD: ModeSpec(armable=True, guided=False, entry=HOLD),
    CopterMode.BRAKE: ModeSpec(armable=False, guided=False, entry=BRAKE),
    CopterMode.LAND: ModeSpec(armable=False, guided=False, entry=LAND),
    CopterMode.RTL: ModeSpec(armable=False, guided=False, entry=RTL),
    CopterMode.AUTO: ModeSpec(armable=False, guided=False, entry=AUTO),
}
"""Supported modes; others are refused (there is no pilot). Arming in AUTO is refused, as ArduCopter's
default AUTO_OPTIONS: arm in GUIDED, then switch to AUTO (its first item must be a NAV_TAKEOFF)."""


class Event(Enum):
    """What can happen to an airframe."""

    ARM = "arm"
    DISARM = "disarm"
    FORCE_DISARM = "force_disarm"
    TAKEOFF = "takeoff"
    REACHED_ALTITUDE = "reached_altitude"
    LAND = "land"
    HOLD = "hold"
    TOUCHDOWN = "touchdown"
    DISARM_DELAY = "disarm_delay"
    CRASH = "crash"


_IN_AIR = (Phase.TAKEOFF, Phase.FLYING, Phase.LANDING)

TRANSITIONS: dict[tuple[Phase, Event], Phase] = {
    (Phase.GROUND_DISARMED, Event.ARM): Phase.GROUND_ARMED,
    (Phase.GROUND_ARMED, Event.DISARM): Phase.GROUND_DISARMED,
    (Phase.GROUND_ARMED, Event.DISARM_DELAY): Phase.GROUND_DISARMED,
    (Phase.GROUND_ARMED, Event.LAND): Phase.GROUND_DISARMED,
    (Phase.GROUND_ARMED, Event.TAKEOFF): Phase.TAKEOFF,
    (Phase.TAKEOFF, Event.REACHED_ALTITUDE): Phase.FLYING,
    (Phase.TAKEOFF, Event.HOLD): Phase.FLYING,
    (Phase.TAKEOFF, Event.LAND): Phase.LANDING,
    (Phase.FLYING, Event.LAND): Phase.LANDING,
    (Phase.FLYING, Event.TOUCHDOWN): Phase.GROUND_ARMED,
    (Phase.LANDING, Event.HOLD): Phase.FLYING,
    (Phase.LANDING, Event.TOUCHDOWN): Phase.GROUND_DISARMED,
    (Phase.FALLING, Event.TOUCHDOWN): Phase.GROUND_DISARMED,
    **{(p, Event.FORCE_DISARM): Phase.FALLING for p in _IN_AIR},
    **{(p, Event.CRASH): Phase.CRASHED for p in Phase if p != Phase.CRASHED},
}


def next_phase(phase: Phase, event: Event) -> Phase | None:
    """The phase `event` leads to from `phase`, or None if the table has no such transition."""
    return TRANSITIONS.get((phase, event))
