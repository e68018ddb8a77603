"""The fleet's state as named arrays (one row per vehicle), shared by autopilot, controller and telemetry.

Horizontal positions are world NED metres about the world origin; a vehicle's LOCAL_NED is the
world frame shifted to its home (`home_ne`). Altitudes are metres above home (the ground is flat).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from flock_mav.protocol.modes import CopterMode
from sim_vehicle.control import H_IDLE, V_GROUND


class Phase(IntEnum):
    """Where the airframe is in its life cycle; the autopilot's transition table works on these."""

    GROUND_DISARMED = 0
    GROUND_ARMED = 1
    TAKEOFF = 2
    FLYING = 3
    LANDING = 4
    FALLING = 5
    CRASHED = 6


AIRBORNE = (Phase.TAKEOFF, Phase.FLYING, Phase.LANDING, Phase.FALLING)

# plain ints of the phases and of GUIDED, for the per-frame numpy paths (enum lookups are slow there)
GROUND_DISARMED, GROUND_ARMED, TAKEOFF, FLYING, LANDING, FALLING, CRASHED = (int(p) for p in Phase)
GUIDED = int(CopterMode.GUIDED)


@dataclass
class FleetState:
    """Arrays of every vehicle's state. Built once; rows are updated in place."""

    n: int
    home_ne: np.ndarray
    pos_ne: np.ndarray = field(init=False)
    vel_ne: np.ndarray = field(init=False)
    alt_m: np.ndarray = field(init=False)
    climb_m_s: np.ndarray = field(init=False)
    yaw_rad: np.ndarray = field(init=False)
    target_yaw_rad: np.ndarray = field(init=False)
    acc_cmd_ne: np.ndarray = field(init=False)
    armed: np.ndarray = field(init=False)
    mode: np.ndarray = field(init=False)
    phase: np.ndarray = field(init=False)
    crashed: np.ndarray = field(init=False)
    h_mode: np.ndarray = field(init=False)
    v_mode: np.ndarray = field(init=False)
    target_ne: np.ndarray = field(init=False)
    target_vel_ne: np.ndarray = field(init=False)
    target_acc_ne: np.ndarray = field(init=False)
    target_alt_m: np.ndarray = field(init=False)
    takeoff_alt_m: np.ndarray = field(init=False)
    target_type_mask: np.ndarray = field(init=False)
    last_setpoint_us: np.ndarray = field(init=False)
    landed_since_us: np.ndarray = field(init=False)
    rtl_stage: np.ndarray = field(init=False)
    home_pos_ne: np.ndarray = field(init=False)
    """Home as HOME_POSITION, RTL and the fence see it (DO_SET_HOME moves it; LOCAL_NED stays at home_ne)."""
    fence_enabled: np.ndarray = field(init=False)
    fence_breach: np.ndarray = field(init=False)
    """Breach bits of sim_vehicle/fence.py (0: inside, or fence off)."""
    speed_max_m_s: np.ndarray = field(init=False)
    accel_max_m_s2: np.ndarray = field(init=False)
    lean_accel_m_s2: np.ndarray = field(init=False)
    speed_up_m_s: np.ndarray = field(init=False)
    speed_down_m_s: np.ndarray = field(init=False)
    land_speed_m_s: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        n = self.n
        self.home_ne = np.asarray(self.home_ne, dtype=np.float64).reshape(n, 2).copy()
        self.pos_ne = self.home_ne.copy()
        self.vel_ne = np.zeros((n, 2))
        self.alt_m = np.zeros(n)
        self.climb_m_s = np.zeros(n)
        self.yaw_rad = np.zeros(n)
        self.target_yaw_rad = np.full(n, np.nan)
        self.acc_cmd_ne = np.zeros((n, 2))
        self.armed = np.zeros(n, dtype=bool)
        self.mode = np.full(n, int(CopterMode.STABILIZE), dtype=np.int64)
        self.phase = np.full(n, int(Phase.GROUND_DISARMED), dtype=np.int64)
        self.crashed = np.zeros(n, dtype=bool)
        self.h_mode = np.full(n, H_IDLE, dtype=np.int64)
        self.v_mode = np.full(n, V_GROUND, dtype=np.int64)
        self.target_ne = self.home_ne.copy()
        self.target_vel_ne = np.zeros((n, 2))
        self.target_acc_ne = np.zeros((n, 2))
        self.target_alt_m = np.zeros(n)
        self.takeoff_alt_m = np.zeros(n)
        self.target_type_mask = np.zeros(n, dtype=np.int64)
        self.last_setpoint_us = np.zeros(n, dtype=np.int64)
        self.landed_since_us = np.zeros(n, dtype=np.int64)
        self.rtl_stage = np.zeros(n, dtype=np.int64)
        self.home_pos_ne = self.home_ne.copy()
        self.fence_enabled = np.ones(n, dtype=bool)
        self.fence_breach = np.zeros(n, dtype=np.int64)
        # controller limits, from the parameters (Autopilot.refresh_limits)
        self.speed_max_m_s = np.full(n, 5.0)
        self.accel_max_m_s2 = np.full(n, 2.5)
        self.lean_accel_m_s2 = np.full(n, 5.66)
        self.speed_up_m_s = np.full(n, 2.5)
        self.speed_down_m_s = np.full(n, 1.5)
        self.land_speed_m_s = np.full(n, 0.5)

    def local_ne(self, i: int | slice | np.ndarray = slice(None)) -> np.ndarray:
        """Positions in each vehicle's own LOCAL_NED (north, east)."""
        return self.pos_ne[i] - self.home_ne[i]

    def in_air(self) -> np.ndarray:
        """(n,) True for vehicles whose phase is airborne."""
        return np.isin(self.phase, [int(p) for p in AIRBORNE])
