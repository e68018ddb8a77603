"""The horizontal plane behind a tiny interface: pymunk for real, a point-mass stand-in for unit tests.

Coordinates are world NED metres about the world origin: x north, y east (pymunk's x and y).
Vehicles are dynamic discs pushed by forces; obstacles are static discs and convex polygons.
Contacts really bounce, and the backend reports each new one (who, impulse) once.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import pymunk
import pymunk.batch

try:  # chipmunk's C calls behind pymunk.batch and Space.step, called directly: see PymunkPlane.step
    from pymunk._chipmunk import ffi as _ffi
    from pymunk._chipmunk import lib as _lib
except ImportError:  # pragma: no cover - a pymunk without its private module: the public path only
    _ffi = _lib = None

from flock_mav.obstacles import ConvexPolygon, Disc, Obstacle
from flock_mav.protocol.frames import thesis_to_ned
from sim_vehicle.config import VehicleSpec

VEHICLE_TYPE = 1
OBSTACLE_TYPE = 2
NO_INDEX = -1
DIRECT_C_PYMUNK = ("7.4.",)
"""pymunk versions whose private internals the direct C path was checked against (the same C calls as
its public path, so the same bits: tests/test_sim_frame_digest.py); any other version takes the public path."""


def direct_c_available() -> bool:
    """Whether this pymunk is one the direct C path of the physics step was checked against."""
    return _lib is not None and pymunk.version.startswith(DIRECT_C_PYMUNK)


@dataclass(frozen=True, slots=True)
class Contact:
    """A contact that began during substep `substep` of a step: vehicle with vehicle `other` or obstacle."""

    substep: int
    vehicle: int
    other: int
    obstacle: int
    impulse_ns: float


class PhysicsBackend(Protocol):
    """What the world needs from a physics engine."""

    n: int

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """(positions, velocities), each (n, 2) north, east: metres and m/s."""

    def step(self, forces_ne: np.ndarray, dt_s: float, substeps: int) -> list[Contact]:
        """Advance `substeps` steps of dt_s with `forces_ne` (n, 2) newtons held; the contacts that began."""

    def freeze(self, index: int) -> None:
        """Vehicle `index` stops for good and becomes an immovable obstacle."""


class PymunkBackend:
    """Vehicles as pymunk dynamic circles in one space with static obstacles."""

    def __init__(
        self,
        starts_ne: np.ndarray,
        spec: VehicleSpec,
        obstacles: Sequence[Obstacle] = (),
        interacts: Callable[[int, int], bool] | None = None,
    ) -> None:
        starts = np.asarray(starts_ne, dtype=np.float64).reshape(-1, 2)
        self.n = len(starts)
        self._space = pymunk.Space()
        self._space.iterations = 10
        self._interacts = interacts
        self._bodies: list[pymunk.Body] = []
        self._index_of: dict[pymunk.Shape, int] = {}
        self._obstacle_of: dict[pymunk.Shape, int] = {}
        for i, (north, east) in enumerate(starts):
            body = pymunk.Body(spec.mass_kg, float("inf"))
            body.position = (float(north), float(east))
            shape = pymunk.Circle(body, spec.radius_m)
            shape.elasticity = spec.elasticity
            shape.friction = 0.3
            shape.collision_type = VEHICLE_TYPE
            self._space.add(body, shape)
            self._bodies.append(body)
            self._index_of[shape] = i
        for k, obstacle in enumerate(obstacles):
            shape = _static_shape(self._space.static_body, obstacle)
            shape.elasticity = spec.elasticity
            shape.friction = 0.3
            shape.collision_type = OBSTACLE_TYPE
            self._space.add(shape)
            self._obstacle_of[shape] = k
        self._touching: set[tuple[int, int, int]] = set()
        self._new: list[Contact] = []
        self._substep = 0
        self._space.on_collision(
            VEHICLE_TYPE, VEHICLE_TYPE, pre_solve=self._pre_vv, post_solve=self._post, separate=self._separate
        )
        self._space.on_collision(VEHICLE_TYPE, OBSTACLE_TYPE, post_solve=self._post, separate=self._separate)
        # one Buffer for the run, reading self._forces in place: pymunk never frees a Buffer's C arrays
        self._buf_in = pymunk.batch.Buffer()
        self._buf_out = pymunk.batch.Buffer()
        self._fields_out = pymunk.batch.BodyFields.POSITION | pymunk.batch.BodyFields.VELOCITY
        # what pymunk.batch.set_space_bodies and Space.step do in C, prepared once: their Python wrappers
        # cost more than chipmunk's step itself for a small fleet (the same C calls, so the same bits)
        self.direct_c = direct_c_available()
        if self.direct_c:
            self._prepare_direct_c()
        self._native_order()

    def _prepare_direct_c(self) -> None:
        """The batch records and iterators chipmunk's calls take, made once for the run."""
        self._set_forces = _ffi.new("pmBatchedData *")
        self._set_forces.fields = pymunk.batch.BodyFields.FORCE.value
        self._set_forces.floatArray = self._buf_in._float_arr
        self._set_forces.intArray = self._buf_in._int_arr
        self._get_state = _ffi.new("pmBatchedData *")
        self._get_state.fields = self._fields_out.value
        self._get_state.floatArray = self._buf_out._float_arr
        self._get_state.intArray = self._buf_out._int_arr
        self._set_iter = _ffi.addressof(_lib, "pmSpaceBodySetIteratorFuncBatched")
        self._get_iter = _ffi.addressof(_lib, "pmSpaceBodyGetIteratorFuncBatched")

    def _native_order(self) -> None:
        """Map pymunk's batch order (every body, static ones included) to our vehicle indices."""
        buf = pymunk.batch.Buffer()
        pymunk.batch.get_space_bodies(self._space, pymunk.batch.BodyFields.BODY_ID, buf)
        ids = np.frombuffer(buf.int_buf(), dtype=np.int64)
        index = {b.id: i for i, b in enumerate(self._bodies)}
        order = np.array([index.get(int(x), NO_INDEX) for x in ids], dtype=np.int64)
        vehicles = order[order != NO_INDEX]
        if sorted(vehicles.tolist()) != list(range(self.n)):
            raise AssertionError("pymunk batch order does not cover every vehicle once")
        self._records = len(order)
        self._slots = np.flatnonzero(order != NO_INDEX)  # batch record of each listed vehicle
        self._slot_vehicle = order[self._slots]  # ... and which vehicle it is
        self._forces = np.zeros(2 * self._records)
        self._buf_in.set_float_buf(self._forces)
        # the usual case: a record per vehicle, in vehicle order (slices instead of fancy indexing)
        self._in_order = self._records == self.n and bool((order == np.arange(self.n)).all())

    def _key(self, arbiter: pymunk.Arbiter) -> tuple[int, int, int]:
        a, b = arbiter.shapes
        i = self._index_of.get(a, NO_INDEX)
        if b in self._obstacle_of:
            return (i, NO_INDEX, self._obstacle_of[b])
        j = self._index_of.get(b, NO_INDEX)
        return (min(i, j), max(i, j), NO_INDEX)

    def _pre_vv(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        if self._interacts is not None:
            a, b = arbiter.shapes
            arbiter.process_collision = self._interacts(self._index_of[a], self._index_of[b])

    def _post(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        key = self._key(arbiter)
        if key not in self._touching:
            self._touching.add(key)
            impulse = float(arbiter.total_impulse.length)
            self._new.append(Contact(self._substep, key[0], key[1], key[2], impulse))

    def _separate(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        self._touching.discard(self._key(arbiter))

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        self._buf_out.clear()
        if self.direct_c:
            _lib.cpSpaceEachBody(self._space._space, self._get_iter, self._get_state)
        else:
            pymunk.batch.get_space_bodies(self._space, self._fields_out, self._buf_out)
        raw = np.frombuffer(self._buf_out.float_buf(), dtype=np.float64).reshape(-1, 4)
        if self._in_order:
            return raw[:, 0:2].copy(), raw[:, 2:4].copy()
        raw = raw[self._slots]
        pos = np.empty((self.n, 2))
        vel = np.empty((self.n, 2))
        pos[self._slot_vehicle] = raw[:, 0:2]
        vel[self._slot_vehicle] = raw[:, 2:4]
        return pos, vel

    def step(self, forces_ne: np.ndarray, dt_s: float, substeps: int) -> list[Contact]:
        per_record = self._forces.reshape(-1, 2)
        if self._in_order:
            per_record[:] = forces_ne
        else:
            per_record[self._slots] = np.asarray(forces_ne, dtype=np.float64)[self._slot_vehicle]
        self._new = []
        space = self._space
        if not self.direct_c or (space._bodies_to_check or space._add_later or space._remove_later
                                 or space._post_step_callbacks):
            for k in range(substeps):  # pymunk's own path: another version, or checks or deferred work to do
                self._substep = k
                pymunk.batch.set_space_bodies(space, pymunk.batch.BodyFields.FORCE, self._buf_in)
                space.step(dt_s)
            return self._new
        cspace, forces, farr = space._space, self._set_forces, self._buf_in._float_arr
        records = farr.num
        space._locked = True  # as Space.step: a callback's add or remove is deferred
        try:
            for k in range(substeps):
                self._substep = k
                # pymunk clears applied forces after every step, so they are set again each substep
                farr.num = 0  # the set iterator's cursor (pymunk.batch.set_space_bodies does the same)
                _lib.cpSpaceEachBody(cspace, self._set_iter, forces)
                farr.num = records
                _lib.cpSpaceStep(cspace, dt_s)
        finally:
            space._locked = False
        space._removed_shapes.clear()
        return self._new

    def freeze(self, index: int) -> None:
        body = self._bodies[index]
        body.body_type = pymunk.Body.KINEMATIC
        body.velocity = (0.0, 0.0)
        self._native_order()


def _static_shape(static_body: pymunk.Body, obstacle: Obstacle) -> pymunk.Shape:
    if isinstance(obstacle, Disc):
        north, east = thesis_to_ned(np.asarray(obstacle.center))
        return pymunk.Circle(static_body, obstacle.radius_m, offset=(float(north), float(east)))
    if isinstance(obstacle, ConvexPolygon):
        ne = thesis_to_ned(np.asarray(obstacle.vertices, dtype=np.float64))
        return pymunk.Poly(static_body, [(float(a), float(b)) for a, b in ne])
    raise TypeError(f"unknown obstacle {obstacle!r}")


class PointMassBackend:
    """For unit tests of other layers only: frictionless point masses, no contacts, exact integration."""

    def __init__(self, starts_ne: np.ndarray, spec: VehicleSpec) -> None:
        self._pos = np.asarray(starts_ne, dtype=np.float64).reshape(-1, 2).copy()
        self.n = len(self._pos)
        self._vel = np.zeros_like(self._pos)
        self._mass = spec.mass_kg
        self._frozen = np.zeros(self.n, dtype=bool)

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        return self._pos.copy(), self._vel.copy()

    def step(self, forces_ne: np.ndarray, dt_s: float, substeps: int) -> list[Contact]:
        acc = np.asarray(forces_ne, dtype=np.float64) / self._mass
        acc[self._frozen] = 0.0
        for _ in range(substeps):  # in chipmunk's order: positions, then velocities
            self._pos += self._vel * dt_s
            self._vel += acc * dt_s
        return []

    def freeze(self, index: int) -> None:
        self._frozen[index] = True
        self._vel[index] = 0.0
