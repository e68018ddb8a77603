"""The k-bound of free-running robots, derived from bounds on their Look intervals, and its run-time check.

Free-running robots Look on their own timers: nothing schedules them, so Definition 8's k is not
promised but implied by the timers' bounds. If every Look interval of every correct robot lies in
[T_min, T_max], then between two consecutive Looks of robot i (at most T_max apart) robot j Looks at
most ceil(T_max / T_min) times (docs/thesis-notes.md, "Free-running agents and the k-bound"). The
mission derives k from that, and each agent checks its own intervals with `LookRateMonitor`.
No clocks here: Look times come in as numbers (seconds of the vehicle's clock).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flock_mav.errors import ParameterError
from flock_mav.schedule.events import LOOK, MOVE, ScheduleEvent

RATIO_SLACK = 1e-9
"""Relative slack on T_max / T_min before the ceiling, so an exact integer ratio is not rounded up by float error."""
CLOCK_TOLERANCE_S = 0.001
"""Default slack of the monitor: Look times come from time_boot_ms, a millisecond clock."""


def free_look_intervals_s(rate_hz: float, rate_spread: float, jitter: float) -> tuple[float, float]:
    """[T_min, T_max] of the free schedule: vehicle i's rate is rate_hz (1 + rate_spread u_i) and each
    interval its period times (1 + jitter v), u_i and v in [-1, 1] (sim_vehicle.scheduler.FreeSchedule)."""
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ParameterError("rate_hz", "must be finite and > 0", rate_hz)
    for name, share in (("rate_spread", rate_spread), ("jitter", jitter)):
        if not (math.isfinite(share) and 0 <= share < 1):
            raise ParameterError(name, "must be within [0, 1)", share)
    slowest_hz = rate_hz * (1.0 - rate_spread)  # a denormal rate underflows to 0 here
    if not slowest_hz > 0:
        raise ParameterError("rate_hz", "too small: the Look intervals are not finite", rate_hz)
    t_min, t_max = (1.0 - jitter) / (rate_hz * (1.0 + rate_spread)), (1.0 + jitter) / slowest_hz
    if not (math.isfinite(t_max) and t_min > 0):
        raise ParameterError("rate_hz", "too small or too large: the Look intervals are not finite", rate_hz)
    return t_min, t_max


AGENT_CLOCK_HZ = 20.0
"""How often a telemetry agent learns its vehicle's time (it asks LOCAL_POSITION_NED at this rate): its
clock, and so its own-clock timer and its Look's wait, advance in steps of 1 / AGENT_CLOCK_HZ."""


def look_wait_bounds_s(latency_s: float, silence_s: float,
                       clock_step_s: float = 1.0 / AGENT_CLOCK_HZ) -> tuple[float, float]:
    """The shortest and longest wait of a telemetry Look for news (flock_mav/agent/neighbours.py).

    A Look ends once every neighbour has a fix received latency + one clock step after it began, or is
    silent (unheard for silence_s): at least latency + step (with one neighbour not silent), at most
    latency + step + silence_s + step (a neighbour last heard just before then falls silent; the clock
    moves in steps).
    """
    for name, v in (("latency_s", latency_s), ("clock_step_s", clock_step_s)):
        if not (math.isfinite(v) and v >= 0):
            raise ParameterError(name, "must be finite and >= 0", v)
    if not (math.isfinite(silence_s) and silence_s > 0):
        raise ParameterError("silence_s", "must be finite and > 0", silence_s)
    return latency_s + clock_step_s, latency_s + 2 * clock_step_s + silence_s


def own_clock_look_intervals_s(t_min_s: float, t_max_s: float, wait_min_s: float, wait_max_s: float,
                               clock_step_s: float = 1.0 / AGENT_CLOCK_HZ) -> tuple[float, float]:
    """[T_min, T_max] between the starts of two Looks of an own-clock telemetry agent whose timer waits
    [t_min_s, t_max_s] from the end of one Look to the start of the next, each Look waiting for news
    [wait_min_s, wait_max_s]: the timer fires on the first clock step at or after its time, so
    T_min = t_min + wait_min and T_max = t_max + step + wait_max (docs/thesis-notes.md, own-clock Looks).
    """
    k_bound(t_min_s, t_max_s)
    if not (math.isfinite(wait_min_s) and math.isfinite(wait_max_s) and 0 <= wait_min_s <= wait_max_s):
        raise ParameterError("look wait", "needs finite 0 <= shortest <= longest", (wait_min_s, wait_max_s))
    if not (math.isfinite(clock_step_s) and clock_step_s >= 0):
        raise ParameterError("clock_step_s", "must be finite and >= 0", clock_step_s)
    return t_min_s + wait_min_s, t_max_s + clock_step_s + wait_max_s


def k_bound(t_min_s: float, t_max_s: float) -> int:
    """Definition 8's k implied by Look intervals in [t_min_s, t_max_s]: ceil(T_max / T_min).

    Looks of j in a half-open interval (L_i^m, L_i^(m+1)] of length <= T_max, at least T_min apart:
    (count - 1) T_min <= t_last - t_first < T_max, so count <= ceil(T_max / T_min).
    """
    if not (math.isfinite(t_min_s) and math.isfinite(t_max_s) and 0 < t_min_s <= t_max_s):
        raise ParameterError("look interval", "needs finite 0 < T_min <= T_max", (t_min_s, t_max_s))
    return max(1, math.ceil(t_max_s / t_min_s * (1.0 - RATIO_SLACK)))


def free_k_bound(rate_spread: float, jitter: float, rate_hz: float = 1.0) -> int:
    """k of the free schedule: ceil((1 + jitter)(1 + rate_spread) / ((1 - jitter)(1 - rate_spread))),
    whatever the rate (it scales T_min and T_max alike)."""
    return k_bound(*free_look_intervals_s(rate_hz, rate_spread, jitter))


def still_looks_bound(t_min_s: float, t_max_s: float, reaction_s: float) -> int:
    """Most consecutive Looks at which an observer can see a correct free-running robot unchanged.

    The robot stands still from the end of one move to the start of the next: less than one interval
    T_max plus its reaction (the answer to a Look reaching its vehicle and moving it, at most
    reaction_s). An observer Looks at most ceil((T_max + reaction_s) / T_min) times in such a span;
    Algorithm 1 is accurate when its threshold is at least that (2k in ASYNC is, while reaction_s <= T_max).
    """
    if not (math.isfinite(reaction_s) and reaction_s >= 0):
        raise ParameterError("reaction_s", "must be finite and >= 0", reaction_s)
    return k_bound(t_min_s, t_max_s + reaction_s)


SHORT = "short"
"""A Look interval below T_min: this robot Looks too often for the others' k."""
LONG = "long"
"""A Look interval above T_max: the others may see this robot still for too many of their Looks."""
SLOW_ANSWER = "slow answer"
"""A Look answered (its move sent) later than the reaction the detector's threshold allows."""


def reaction_bound_s(t_min_s: float, t_max_s: float, threshold: int) -> float:
    """The longest reaction (Look to the vehicle moving) under which an observer sees a correct robot
    unchanged at most `threshold` times: threshold T_min - T_max (still_looks_bound's inverse)."""
    k_bound(t_min_s, t_max_s)
    return threshold * t_min_s - t_max_s


def free_running_schedule(n: int, rate_hz: float, rate_spread: float, jitter: float, duration_s: float,
                          rng: np.random.Generator, reaction_s: float = 0.0,
                          move_s: float = 0.0) -> list[ScheduleEvent]:
    """The free schedule's Looks as engine decisions (replayable by `flock_mav.lcm`): robot i at rate
    rate_hz (1 + rate_spread u_i), each interval its period times (1 + jitter v), as the simulator
    draws them; each Look's Move starts up to reaction_s later and lasts up to move_s, both drawn and
    cut short to end before the robot's next Look (a CORDA cycle completes before the next Look)."""
    free_look_intervals_s(rate_hz, rate_spread, jitter)  # validates the rates
    if not (math.isfinite(reaction_s) and math.isfinite(move_s) and reaction_s >= 0 and move_s >= 0):
        raise ParameterError("reaction_s, move_s", "must be finite and >= 0", (reaction_s, move_s))
    periods = 1.0 / (rate_hz * (1.0 + rate_spread * rng.uniform(-1.0, 1.0, size=n)))
    out: list[ScheduleEvent] = []
    for i in range(n):
        t = float(rng.uniform(0.0, 1.0) * periods[i])
        while t < duration_s:
            interval = float(periods[i] * (1.0 + jitter * rng.uniform(-1.0, 1.0)))
            start = t + min(float(rng.uniform(0.0, reaction_s)), 0.5 * interval)
            end = min(start + float(rng.uniform(0.0, move_s)), t + 0.99 * interval)
            out.append(ScheduleEvent(t, LOOK, i))
            out.append(ScheduleEvent(start, MOVE, i, end, 1.0))
            t += interval
    # at one instant a Move goes before a Look (its robot Looked earlier), so no robot Looks twice first
    return sorted(out, key=lambda e: (e.t, e.kind != MOVE, e.robot))


@dataclass(frozen=True)
class RateViolation:
    """One interval outside its bound: kind (SHORT, LONG, SLOW_ANSWER), when (vehicle clock), how long."""

    kind: str
    t_s: float
    interval_s: float
    bound_s: float

    def describe(self) -> str:
        """The agent's log line."""
        what = {SHORT: ("Look interval", "below T_min"), LONG: ("Look interval", "above T_max"),
                SLOW_ANSWER: ("Look-to-answer time", "above the reaction bound")}[self.kind]
        return (f"{what[0]} {self.interval_s:.3f} s at t = {self.t_s:.3f} s is {what[1]} = {self.bound_s:.3f} s: "
                f"the free-running k-bound and Algorithm 1's threshold assume it is not "
                f"(docs/thesis-notes.md, free-running agents)")


class LookRateMonitor:
    """Checks one robot's own Look times (vehicle clock, seconds) against [T_min, T_max].

    Feed every new Look (not a resent copy of one) to `look`: it returns a RateViolation when the
    interval since the previous Look leaves [T_min - tolerance, T_max + tolerance], else None. A time
    equal to the previous one is the same Look again (ignored); an earlier one means the clock
    restarted (a vehicle reboot): the monitor starts over from it. With `reaction_max_s`, `answered`
    checks the time from a Look to its answer (the detector's threshold 2k assumes it is at most T_max).
    """

    def __init__(self, t_min_s: float, t_max_s: float, tolerance_s: float = CLOCK_TOLERANCE_S,
                 reaction_max_s: float | None = None) -> None:
        k_bound(t_min_s, t_max_s)  # validates the bounds
        if not (math.isfinite(tolerance_s) and 0 <= tolerance_s < t_min_s):
            raise ParameterError("tolerance_s", "must be finite, >= 0 and below T_min", tolerance_s)
        if reaction_max_s is not None and not (math.isfinite(reaction_max_s) and reaction_max_s > 0):
            raise ParameterError("reaction_max_s", "must be finite and > 0", reaction_max_s)
        self.t_min_s = t_min_s
        self.t_max_s = t_max_s
        self.tolerance_s = tolerance_s
        self.reaction_max_s = reaction_max_s
        self.last_s: float | None = None
        self.looks = 0
        self.counts = {SHORT: 0, LONG: 0, SLOW_ANSWER: 0}
        self.restarts = 0
        self.shortest_s = math.inf
        self.longest_s = 0.0
        self.slowest_answer_s = 0.0

    @property
    def violations(self) -> int:
        """Violations of every kind so far."""
        return sum(self.counts.values())

    def look(self, t_s: float) -> RateViolation | None:
        """A new Look at t_s: the violation its interval makes, if any."""
        last = self.last_s
        if last is not None and t_s == last:
            return None
        self.looks += 1
        self.last_s = t_s
        if last is None:
            return None
        if t_s < last:
            self.restarts += 1
            return None
        dt = t_s - last
        self.shortest_s = min(self.shortest_s, dt)
        self.longest_s = max(self.longest_s, dt)
        if dt < self.t_min_s - self.tolerance_s:
            return self._count(RateViolation(SHORT, t_s, dt, self.t_min_s))
        if dt > self.t_max_s + self.tolerance_s:
            return self._count(RateViolation(LONG, t_s, dt, self.t_max_s))
        return None

    def answered(self, look_t_s: float, t_s: float) -> RateViolation | None:
        """The Look at look_t_s was answered at t_s (both vehicle clock): a SLOW_ANSWER if too late."""
        dt = t_s - look_t_s
        self.slowest_answer_s = max(self.slowest_answer_s, dt)
        if self.reaction_max_s is None or dt <= self.reaction_max_s + self.tolerance_s:
            return None
        return self._count(RateViolation(SLOW_ANSWER, t_s, dt, self.reaction_max_s))

    def _count(self, v: RateViolation) -> RateViolation:
        self.counts[v.kind] += 1
        return v

    def counters(self) -> dict[str, float | int | None]:
        """For the agent's status line and log: Looks, violations by kind, the extreme intervals."""
        return {"looks": self.looks, "rate_violations": self.violations, "too_short": self.counts[SHORT],
                "too_long": self.counts[LONG], "slow_answers": self.counts[SLOW_ANSWER],
                "clock_restarts": self.restarts,
                "shortest_s": None if math.isinf(self.shortest_s) else self.shortest_s,
                "longest_s": None if math.isinf(self.shortest_s) else self.longest_s,
                "slowest_answer_s": self.slowest_answer_s}
