"""A copter's position controller, vectorized over the fleet: targets in, accelerations out.

Horizontal: like ArduCopter's GUIDED position controller, a square-root shaped position loop gives
a velocity (bounded by WPNAV_SPEED), a PI velocity loop gives an acceleration (bounded by the lean
angle limit); the world applies it as a force. Vertical: a simple first-order model outside pymunk
(climb and descent rates bounded, landing at LAND_SPEED). Pure numpy; no clock, no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

GRAVITY_M_S2 = 9.80665
_clip = getattr(getattr(np, "_core", None), "umath", np).clip
"""np.clip's ufunc itself (what np.clip ends in for float arrays, without its Python layers)."""


def any_of(a: np.ndarray) -> bool:
    """a.any() for the per-frame paths: count_nonzero is C all the way (a.any() has Python layers)."""
    return np.count_nonzero(a) != 0


def all_of(a: np.ndarray) -> bool:
    """a.all() for the per-frame paths (see any_of)."""
    return np.count_nonzero(a) == a.size

# horizontal mode of each vehicle's controller
H_IDLE = 0
"""On the ground: no thrust (ground friction holds it)."""
H_POSITION = 1
"""Fly to and hold target_ne (with target_vel_ne as feed-forward)."""
H_VELOCITY = 2
"""Hold target_vel_ne."""
H_ACCEL = 3
"""Apply target_acc_ne."""
H_BRAKE = 4
"""Stop as fast as allowed, then hold where stopped."""

# vertical mode
V_GROUND = 0
V_ALTITUDE = 1
"""Climb or descend to target_alt_m."""
V_LAND = 2
"""Descend at the landing speed until touchdown."""
V_FALL = 3
"""Motors stopped in the air: free fall."""


@dataclass(frozen=True)
class Gains:
    """Controller gains (ArduCopter's PSC_* defaults in spirit)."""

    pos_p: float = 1.0
    vel_p: float = 2.0
    disturbance_tau_s: float = 1.0
    """Time constant of the disturbance (wind) estimate that replaces an integrator."""
    disturbance_max_m_s2: float = 5.0
    alt_p: float = 2.0
    accel_z_m_s2: float = 2.5
    ground_friction_s: float = 8.0
    """On the ground a landed vehicle's horizontal speed decays at this rate (1/s)."""
    yaw_rate_rad_s: float = math.radians(90.0)


def lean_limited_accel(angle_max_rad: float) -> float:
    """The horizontal acceleration a copter can reach at its maximum lean angle."""
    return GRAVITY_M_S2 * math.tan(angle_max_rad)


def sqrt_speed(distance_m: np.ndarray, kp: float, accel_m_s2: np.ndarray) -> np.ndarray:
    """Speed toward a target `distance_m` away: linear near it, sqrt(2 a d) far (no overshoot)."""
    linear_limit = accel_m_s2 / (kp * kp)
    far = 0.5 * linear_limit
    np.subtract(distance_m, far, out=far)
    np.multiply(2.0 * accel_m_s2, far, out=far)
    np.maximum(far, 0.0, out=far)
    np.sqrt(far, out=far)
    return np.where(distance_m <= linear_limit, kp * distance_m, far)


def clamp_norm(v: np.ndarray, limit: np.ndarray | float, out: np.ndarray | None = None) -> np.ndarray:
    """Rows of v (m, 2) scaled down so that |row| <= limit (m,) or a scalar; into `out` if given (may be v)."""
    sq = v * v
    scale = np.sqrt(sq[:, 0] + sq[:, 1])
    np.maximum(scale, 1e-12, out=scale)
    np.divide(limit, scale, out=scale)
    np.minimum(scale, 1.0, out=scale)
    return np.multiply(v, scale[:, None], out=out)


def stopping_point(pos_ne: np.ndarray, vel_ne: np.ndarray, accel_m_s2: np.ndarray) -> np.ndarray:
    """Where each vehicle comes to rest braking at accel_m_s2 (where LOITER and GUIDED start holding)."""
    speed = np.sqrt((vel_ne * vel_ne).sum(axis=1))
    dist = speed * speed / (2.0 * np.maximum(accel_m_s2, 1e-6))
    return pos_ne + vel_ne * (dist / np.maximum(speed, 1e-9))[:, None]


class HorizontalController:
    """The fleet's horizontal position controllers.

    Instead of a velocity integrator (whose zero makes every step overshoot), a disturbance
    observer estimates the acceleration the world adds beyond the command (wind, unmodelled drag)
    from the measured velocity change, low-pass filtered, and cancels it.
    """

    def __init__(self, n: int, gains: Gains) -> None:
        self.gains = gains
        self.disturbance = np.zeros((n, 2))
        self._prev_vel: np.ndarray | None = None
        self._prev_acc = np.zeros((n, 2))

    def accel(
        self,
        mode: np.ndarray,
        pos_ne: np.ndarray,
        vel_ne: np.ndarray,
        target_ne: np.ndarray,
        target_vel_ne: np.ndarray,
        target_acc_ne: np.ndarray,
        speed_max_m_s: np.ndarray,
        accel_max_m_s2: np.ndarray,
        lean_accel_m_s2: np.ndarray,
        dt_s: float,
        drag_per_mass_s: float = 0.0,
    ) -> np.ndarray:
        """(n, 2) commanded acceleration, north and east, m/s^2.

        drag_per_mass_s: the airframe's linear drag over its mass (1/s), fed forward so that still
        air costs no integrator; wind is what the integrator is for.
        """
        # temporaries are worked on in place (out=): the fleet is small, numpy's per-call cost is the frame's
        g = self.gains
        err = target_ne - pos_ne
        sq = err * err
        dist = np.sqrt(sq[:, 0] + sq[:, 1])
        speed = sqrt_speed(dist, g.pos_p, accel_max_m_s2)
        np.maximum(dist, 1e-9, out=dist)
        np.divide(speed, dist, out=speed)
        v_des = np.multiply(err, speed[:, None], out=err)
        position = mode == H_POSITION
        everyone = all_of(position)  # the usual case: every vehicle holding or flying to a position
        if everyone:
            v_des += target_vel_ne
            flying = position
        else:
            v_des[position] += target_vel_ne[position]
            velocity = mode == H_VELOCITY
            v_des[velocity] = target_vel_ne[velocity]
            v_des[mode == H_BRAKE] = 0.0
            flying = position | velocity | (mode == H_BRAKE)
        clamp_norm(v_des, speed_max_m_s, out=v_des)
        if self._prev_vel is not None:
            seen = vel_ne - self._prev_vel
            seen /= dt_s
            seen -= self._prev_acc
            seen -= self.disturbance
            seen *= dt_s / g.disturbance_tau_s
            self.disturbance += seen
            if not everyone and not all_of(flying):
                self.disturbance[~flying] = 0.0
            clamp_norm(self.disturbance, g.disturbance_max_m_s2, out=self.disturbance)
        acc = v_des - vel_ne
        acc *= g.vel_p
        acc -= self.disturbance
        acc += drag_per_mass_s * v_des
        if everyone:
            acc += target_acc_ne
        else:
            acc[position] += target_acc_ne[position]
            accel = mode == H_ACCEL
            acc[accel] = target_acc_ne[accel]
            idle = mode == H_IDLE
            if any_of(idle):
                acc[idle] = -g.ground_friction_s * vel_ne[idle]
                return self._remember(vel_ne, clamp_norm(acc, np.where(idle, np.inf, lean_accel_m_s2), out=acc),
                                      drag_per_mass_s)
        return self._remember(vel_ne, clamp_norm(acc, lean_accel_m_s2, out=acc), drag_per_mass_s)

    def _remember(self, vel_ne: np.ndarray, acc: np.ndarray, drag_per_mass_s: float) -> np.ndarray:
        """Keep what the observer needs next time: this velocity and the acceleration we expect."""
        if self._prev_vel is None:
            self._prev_vel = vel_ne.copy()
        else:
            np.copyto(self._prev_vel, vel_ne)
        np.multiply(drag_per_mass_s, vel_ne, out=self._prev_acc)
        np.subtract(acc, self._prev_acc, out=self._prev_acc)
        return acc


def vertical_step(
    mode: np.ndarray,
    alt_m: np.ndarray,
    climb_m_s: np.ndarray,
    target_alt_m: np.ndarray,
    speed_up_m_s: np.ndarray,
    speed_down_m_s: np.ndarray,
    land_speed_m_s: np.ndarray,
    gains: Gains,
    dt_s: float,
) -> tuple[np.ndarray, np.ndarray]:
    """One step of the vertical model: (altitude above home, climb rate), both (n,), up positive."""
    want = target_alt_m - alt_m
    want *= gains.alt_p
    _clip(want, -speed_down_m_s, speed_up_m_s, out=want)
    step = gains.accel_z_m_s2 * dt_s
    if all_of(mode == V_ALTITUDE):  # the usual case: everyone flying
        climb = _clip(want, climb_m_s - step, climb_m_s + step, out=want)
    else:
        landing = mode == V_LAND
        want[landing] = -land_speed_m_s[landing]
        climb = _clip(want, climb_m_s - step, climb_m_s + step)
        falling = mode == V_FALL
        climb[falling] = climb_m_s[falling] - GRAVITY_M_S2 * dt_s
        climb[mode == V_GROUND] = 0.0
    alt = climb * dt_s
    np.add(alt_m, alt, out=alt)
    on_ground = alt <= 0.0
    if any_of(on_ground):
        alt[on_ground] = 0.0
        climb[on_ground & (climb < 0)] = 0.0
    return alt, climb


def yaw_step(yaw_rad: np.ndarray, target_yaw_rad: np.ndarray, rate_rad_s: float, dt_s: float) -> np.ndarray:
    """Turn toward target_yaw_rad (NaN = keep) at a bounded rate; result in [-pi, pi)."""
    turning = np.flatnonzero(~np.isnan(target_yaw_rad))
    out = yaw_rad.copy()
    if len(turning):
        err = (target_yaw_rad[turning] - yaw_rad[turning] + math.pi) % (2 * math.pi) - math.pi
        turned = yaw_rad[turning] + np.clip(err, -rate_rad_s * dt_s, rate_rad_s * dt_s)
        out[turning] = (turned + math.pi) % (2 * math.pi) - math.pi
    return out
