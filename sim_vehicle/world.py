"""The shared world: one plane of vehicles and obstacles, one clock step at a time. No I/O.

Each frame the controller turns targets into accelerations, wind and drag are added as forces,
the physics backend integrates several fixed substeps, and the vertical model and heading advance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim_vehicle.config import SimConfig
from sim_vehicle.control import (
    H_IDLE,
    V_GROUND,
    Gains,
    HorizontalController,
    all_of,
    any_of,
    vertical_step,
    yaw_step,
)
from sim_vehicle.physics import Contact, PhysicsBackend, PymunkBackend
from sim_vehicle.state import FleetState


@dataclass(frozen=True)
class Collision:
    """A contact in sim time: vehicle with vehicle `other` (or obstacle `obstacle`), impulse N s."""

    t_us: int
    vehicle: int
    other: int
    obstacle: int
    impulse_ns: float


class World:
    """Fleet state + physics + controller, advanced frame by frame."""

    def __init__(
        self,
        config: SimConfig,
        fleet: FleetState,
        rng: np.random.Generator,
        backend: PhysicsBackend | None = None,
        gains: Gains | None = None,
    ) -> None:
        self.config = config
        self.fleet = fleet
        self.gains = gains or Gains()
        self.frame_us = 1_000_000 // config.control_hz
        self.substeps = config.physics_hz // config.control_hz
        self.dt_s = self.frame_us / 1e6
        self._rng = rng
        self.physics = backend or PymunkBackend(
            fleet.home_ne, config.vehicle, config.obstacles, interacts=self._interacts
        )
        self.controller = HorizontalController(fleet.n, self.gains)
        w = config.wind
        to_rad = math.radians(w.from_deg)
        # wind blowing *from* from_deg moves air toward from_deg + 180
        self._wind_ne = -w.speed_m_s * np.array([math.cos(to_rad), math.sin(to_rad)])
        self._gust = np.zeros(2)
        spec = config.vehicle
        self._drag_per_mass_s = spec.drag_kg_s / spec.mass_kg

    def _interacts(self, i: int, j: int) -> bool:
        """Two vehicles touch only when their altitudes overlap (the plane is 2-D, the sky is not)."""
        return abs(float(self.fleet.alt_m[i] - self.fleet.alt_m[j])) < self.config.vehicle.height_m

    def wind_ne(self) -> np.ndarray:
        """Current wind velocity (north, east), m/s, gust included."""
        return self._wind_ne + self._gust

    def step(self, now_us: int) -> list[Collision]:
        """Advance one frame from now_us; returns the collisions that began during it."""
        f = self.fleet
        dt = self.dt_s
        if self.config.wind.gust_m_s > 0:
            # first-order gusts with a 2 s correlation time
            alpha = dt / 2.0
            kick = self.config.wind.gust_m_s * math.sqrt(2 * alpha) * self._rng.normal(size=2)
            self._gust += -alpha * self._gust + kick
        acc = self.controller.accel(
            f.h_mode,
            f.pos_ne,
            f.vel_ne,
            f.target_ne,
            f.target_vel_ne,
            f.target_acc_ne,
            f.speed_max_m_s,
            f.accel_max_m_s2,
            f.lean_accel_m_s2,
            dt,
            self._drag_per_mass_s,
        )
        f.acc_cmd_ne[:] = acc
        spec = self.config.vehicle
        forces = self.wind_ne() - f.vel_ne
        forces *= spec.drag_kg_s
        forces += spec.mass_kg * acc
        grounded = f.h_mode == H_IDLE
        if any_of(grounded):
            forces[grounded] = spec.mass_kg * acc[grounded]  # no drag worth modelling on the ground
        crashed = any_of(f.crashed)
        if crashed:
            forces[f.crashed] = 0.0
        contacts = self.physics.step(forces, dt / self.substeps, self.substeps)
        f.pos_ne[:], f.vel_ne[:] = self.physics.state()
        alt, climb = vertical_step(
            f.v_mode,
            f.alt_m,
            f.climb_m_s,
            f.target_alt_m,
            f.speed_up_m_s,
            f.speed_down_m_s,
            f.land_speed_m_s,
            self.gains,
            dt,
        )
        if crashed:
            live = ~f.crashed
            f.alt_m[live] = alt[live]
            f.climb_m_s[live] = climb[live]
        else:
            f.alt_m[:] = alt
            f.climb_m_s[:] = climb
        if not all_of(np.isnan(f.target_yaw_rad)):  # else yaw_step would change nothing
            turning = ~f.crashed & (f.v_mode != V_GROUND)
            yaw = yaw_step(f.yaw_rad, f.target_yaw_rad, self.gains.yaw_rate_rad_s, dt)
            f.yaw_rad[turning] = yaw[turning]
        return [self._collision(now_us, c) for c in contacts]

    def _collision(self, now_us: int, c: Contact) -> Collision:
        t = now_us + round((c.substep + 1) * self.frame_us / self.substeps)
        return Collision(t, c.vehicle, c.other, c.obstacle, c.impulse_ns)

    def freeze(self, i: int) -> None:
        """Vehicle i stops for good (crash): still an obstacle, never moves again."""
        self.physics.freeze(i)
        self.fleet.vel_ne[i] = 0.0
        self.fleet.climb_m_s[i] = 0.0
