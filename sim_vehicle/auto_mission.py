"""AUTO mode: flies each vehicle's stored mission item by item, as ArduCopter's mode Auto does.

NAV_TAKEOFF climbs (from the ground too: there is no pilot throttle to wait for), NAV_WAYPOINT
flies to a location and holds param1 seconds once within WPNAV_RADIUS, NAV_LAND lands (at its
location if it has one), NAV_RETURN_TO_LAUNCH runs RTL, DO_CHANGE_SPEED sets the speed. Progress is
announced by MISSION_CURRENT (on every change; it is also streamed) and MISSION_ITEM_REACHED. After
the last item the vehicle holds where it is, still in AUTO. Latitude and longitude 0 mean "here",
altitude 0 "this altitude", as in ArduPilot.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from flock_mav.protocol import units
from flock_mav.protocol.dialect import mavlink as R
from sim_vehicle import mission_service as ms
from sim_vehicle.control import H_POSITION, V_ALTITUDE
from sim_vehicle.lifecycle import Event
from sim_vehicle.state import FLYING, GROUND_ARMED, GROUND_DISARMED, TAKEOFF

if TYPE_CHECKING:
    from sim_vehicle.autopilot import Autopilot

ALT_REACHED_M = 0.5
"""A waypoint's altitude counts as reached within this (horizontal: WPNAV_RADIUS)."""
MAX_DO_ITEMS_PER_FRAME = 64

IDLE, RUNNING, HOLDING, COMPLETE = 0, 1, 2, 3
"""A vehicle's AUTO stage: nothing started, flying the current item, holding at it, mission done."""


def alt_above_home(item: ms.MissionItem, home_alt_m: float, current_alt_m: float) -> float:
    """An item's altitude above home: relative frames as is, absolute ones less home's; 0 = current."""
    if item.z == 0.0:
        return current_alt_m
    if item.frame in (R.MAV_FRAME_GLOBAL, R.MAV_FRAME_GLOBAL_INT):
        return item.z - home_alt_m
    return item.z


class AutoMission:
    """Every vehicle's place in its mission and the rules that move it on (state per vehicle)."""

    def __init__(self, n: int) -> None:
        self.missions = [ms.MissionProtocol() for _ in range(n)]
        self.stage = np.zeros(n, dtype=np.int64)
        self.hold_until_us = np.zeros(n, dtype=np.int64)
        self.sub = np.zeros(n, dtype=np.int64)
        """Step within an item (NAV_LAND with a location: 0 flying there, 1 landing)."""
        self.reports: list[tuple[int, str, dict[str, int]]] = []
        """(vehicle, message name, fields) to announce on every link; drained by the autopilot."""

    # ---- entering AUTO ------------------------------------------------------------------------
    def refusal(self, ap: Autopilot, i: int) -> str:
        """Why vehicle i may not enter AUTO now ("" if it may), as ArduCopter's ModeAuto::init."""
        m = self.missions[i]
        if m.count <= 1:
            return "Auto: Missing mission"
        phase = int(ap.fleet.phase[i])
        if phase == GROUND_ARMED:
            first = next((it for it in m.items[1:] if it.command in ms.NAV_COMMANDS), None)
            if first is None or first.command != ms.NAV_TAKEOFF:
                return "Auto: Missing Takeoff Cmd"
        return ""

    def start(self, ap: Autopilot, i: int) -> None:
        """Vehicle i entered AUTO: (re)start its current item, from item 1 if none or done."""
        m = self.missions[i]
        if m.current < 1 or self.stage[i] == COMPLETE:
            self._set_current(i, 1)
        if int(ap.fleet.phase[i]) == GROUND_DISARMED:
            self.stage[i] = IDLE  # waits for arming
            return
        self._begin(ap, i)

    def set_current(self, ap: Autopilot, i: int, seq: int, in_auto: bool) -> bool:
        """MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT: jump to item `seq` (False if invalid)."""
        if not self.missions[i].valid_current(seq):
            return False
        self._set_current(i, seq)
        self.stage[i] = IDLE
        if in_auto and int(ap.fleet.phase[i]) != GROUND_DISARMED:
            self._begin(ap, i)
        return True

    def _set_current(self, i: int, seq: int) -> None:
        m = self.missions[i]
        m.current = seq
        self.reports.append((i, "MISSION_CURRENT", self.current_fields(i)))

    def current_fields(self, i: int) -> dict[str, int]:
        """MISSION_CURRENT fields of vehicle i."""
        m = self.missions[i]
        total = m.count - 1
        if total <= 0:
            state = R.MISSION_STATE_NO_MISSION
        elif self.stage[i] == COMPLETE:
            state = R.MISSION_STATE_COMPLETE
        elif self.stage[i] == IDLE and m.current <= 1:
            state = R.MISSION_STATE_NOT_STARTED
        else:
            state = R.MISSION_STATE_ACTIVE
        return {"seq": m.current, "total": max(total, 0), "mission_state": state, "mission_mode": 0}

    # ---- flying items ---------------------------------------------------------------------------
    def _begin(self, ap: Autopilot, i: int) -> None:
        """Start the current item (and any DO items that complete at once)."""
        m = self.missions[i]
        for _ in range(MAX_DO_ITEMS_PER_FRAME):
            if m.current >= m.count:
                self._complete(ap, i)
                return
            item = m.items[m.current]
            self.sub[i] = 0
            self.stage[i] = RUNNING
            if item.command == ms.DO_CHANGE_SPEED:
                if math.isfinite(item.param2) and item.param2 > 0:
                    ap.fleet.speed_max_m_s[i] = min(item.param2, 20.0)
                self._set_current(i, m.current + 1)
                continue
            self._start_nav(ap, i, item)
            return

    def _start_nav(self, ap: Autopilot, i: int, item: ms.MissionItem) -> None:
        f = ap.fleet
        phase = int(f.phase[i])
        if item.command == ms.NAV_TAKEOFF:
            alt = max(alt_above_home(item, float(ap.builder.home_alt_m[i]), 0.0), 0.5)
            if phase == GROUND_ARMED:
                f.takeoff_alt_m[i] = alt
                ap.fire(i, Event.TAKEOFF)
            else:
                f.target_alt_m[i] = max(alt, float(f.alt_m[i]))
        elif item.command == ms.NAV_WAYPOINT:
            self._fly_to(ap, i, item)
        elif item.command == ms.NAV_LAND:
            if item.x == 0 and item.y == 0:
                self.sub[i] = 1
                ap.fire(i, Event.LAND)
            else:
                self._fly_to(ap, i, item, keep_alt=True)
        elif item.command == ms.NAV_RETURN_TO_LAUNCH:
            ap.start_rtl(i)

    def _fly_to(self, ap: Autopilot, i: int, item: ms.MissionItem, keep_alt: bool = False) -> None:
        f = ap.fleet
        if int(f.phase[i]) == TAKEOFF:
            ap.fire(i, Event.HOLD)
        if item.x == 0 and item.y == 0:
            target = f.pos_ne[i].copy()
        else:
            n, e, _ = ap.plane.to_local(units.e7_to_deg(item.x), units.e7_to_deg(item.y))
            target = np.array([float(n), float(e)])
        here = float(f.alt_m[i])
        alt = here if keep_alt else alt_above_home(item, float(ap.builder.home_alt_m[i]), here)
        f.h_mode[i], f.v_mode[i] = H_POSITION, V_ALTITUDE
        f.target_ne[i] = target
        f.target_alt_m[i] = max(alt, 0.0)
        f.target_vel_ne[i] = 0.0
        f.target_acc_ne[i] = 0.0

    def update(self, ap: Autopilot, now_us: int, in_auto: np.ndarray) -> None:
        """Advance every vehicle in AUTO (`in_auto`, (n,) bool) whose item is done."""
        f = ap.fleet
        for i in np.flatnonzero(in_auto):
            i = int(i)
            stage = int(self.stage[i])
            phase = int(f.phase[i])
            if stage == IDLE:
                if phase != GROUND_DISARMED:
                    self.start(ap, i)
                continue
            if stage == COMPLETE:
                continue
            m = self.missions[i]
            item = m.items[m.current]
            if stage == HOLDING:
                if now_us >= self.hold_until_us[i]:
                    self._set_current(i, m.current + 1)
                    self._begin(ap, i)
                continue
            if self._done(ap, i, item, phase):
                self.reports.append((i, "MISSION_ITEM_REACHED", {"seq": item.seq}))
                hold_s = item.param1 if item.command == ms.NAV_WAYPOINT and math.isfinite(item.param1) else 0.0
                if phase == GROUND_DISARMED:
                    self._complete(ap, i)  # landed: nothing after a landing is flown (ArduCopter disarms)
                elif hold_s > 0:
                    self.stage[i] = HOLDING
                    self.hold_until_us[i] = now_us + int(hold_s * 1e6)
                else:
                    self._set_current(i, m.current + 1)
                    self._begin(ap, i)

    def _done(self, ap: Autopilot, i: int, item: ms.MissionItem, phase: int) -> bool:
        f = ap.fleet
        if item.command == ms.NAV_TAKEOFF:
            return phase == FLYING and float(f.alt_m[i]) >= float(f.target_alt_m[i]) - ALT_REACHED_M
        if item.command == ms.NAV_WAYPOINT:
            return self._arrived(ap, i)
        if item.command == ms.NAV_LAND:
            if self.sub[i] == 0 and self._arrived(ap, i):
                self.sub[i] = 1
                ap.fire(i, Event.LAND)
            return self.sub[i] == 1 and phase in (GROUND_ARMED, GROUND_DISARMED)
        if item.command == ms.NAV_RETURN_TO_LAUNCH:
            return phase in (GROUND_ARMED, GROUND_DISARMED)
        return True

    def _arrived(self, ap: Autopilot, i: int) -> bool:
        f = ap.fleet
        radius = ap.params.get(i, "WPNAV_RADIUS") / 100.0
        d = float(np.hypot(*(f.pos_ne[i] - f.target_ne[i])))
        level = abs(float(f.alt_m[i]) - float(f.target_alt_m[i])) <= ALT_REACHED_M
        return d <= radius and level and int(f.phase[i]) == FLYING

    def _complete(self, ap: Autopilot, i: int) -> None:
        m = self.missions[i]
        m.current = m.count - 1
        self.stage[i] = COMPLETE
        self.reports.append((i, "MISSION_CURRENT", self.current_fields(i)))

    def reset(self, i: int) -> None:
        """The stored mission changed: start from its first item next time."""
        self.stage[i] = IDLE
        self.missions[i].current = 0

