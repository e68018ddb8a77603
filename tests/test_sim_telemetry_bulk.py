"""Telemetry framed in bulk (codec.frame_rows, telemetry.TelemetrySender) gives the datagrams one frame at a
time gives: same bytes, same datagram boundaries, signed or not; a link nobody listens to encodes nothing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flock_mav.protocol import codec
from flock_mav.protocol.link_security import key_from_passphrase
from sim_vehicle.config import Schedule, Security, SimConfig
from sim_vehicle.sim import Simulation
from sim_vehicle.telemetry import LINK_COMPANION, LINK_GROUND, STREAM_INDEX
from sim_vehicle.testing import record_every_link


def _run(bulk: bool, signed: bool, frames: int = 260) -> list[list[bytes]]:
    security = Security(signing_key=key_from_passphrase("bulk") if signed else None, unsigned_ground=signed)
    cfg = SimConfig(count=5, start="hover", speedup=math.inf, schedule=Schedule(rate_hz=2.0, require_agent=True),
                    spacing_m=6.0, security=security)
    sim = Simulation(cfg, sink=True, epoch_us=1_700_000_000_000_000)  # SYSTEM_TIME alike in both runs
    core = sim.core
    core.telemetry.bulk = bulk
    recorders = record_every_link(sim)
    for pair in sim.ports:
        for port in pair:
            if port.signs:
                port._signer.clock_s = lambda: 1.7e9  # both runs sign with the same timestamps
    # links that differ: one stream faster on one vehicle's ground link only, one off on another's companion
    core.rates.set(LINK_GROUND, STREAM_INDEX["ATTITUDE"], 1, 60_000, 0)
    core.rates.set(LINK_COMPANION, STREAM_INDEX["GLOBAL_POSITION_INT"], 3, -1, 0)
    for k in range(frames):
        if k == 120:
            core.crash(4)
        sim.frame()
    sim.close()
    return [r.datagrams for r in recorders]


@pytest.mark.parametrize("signed", [False, True])
def test_bulk_telemetry_sends_the_datagrams_framing_one_by_one_sends(signed):
    each = _run(bulk=False, signed=signed)
    bulk = _run(bulk=True, signed=signed)
    assert sum(len(d) for d in each) > 200
    assert bulk == each
    if signed:
        companion = each[1][0]
        assert companion[2] & codec.INCOMPAT_SIGNED and not each[0][0][2] & codec.INCOMPAT_SIGNED


def test_a_link_nobody_listens_to_encodes_nothing_but_keeps_its_sequence():
    cfg = SimConfig(count=3, start="hover", speedup=math.inf, spacing_m=6.0)
    sim = Simulation(cfg, sink=True)
    deaf = sim.ports[1][LINK_GROUND]
    deaf.endpoint.open_for = lambda kind: False
    heard = sim.ports[0][LINK_GROUND]
    for _ in range(100):
        sim.frame()
    assert deaf.frames == 0 and deaf.endpoint.sent == 0
    assert heard.frames > 50
    assert sim.core.telemetry.skipped == heard.frames
    assert deaf.channel.seq == heard.channel.seq
    sim.close()


def test_frame_rows_matches_frame_for_any_payload_ids_and_flags():
    rng = np.random.default_rng(7)
    names = ("HEARTBEAT", "GPS_RAW_INT", "HOME_POSITION", "EXTENDED_SYS_STATE", "FLOCK_SNAPSHOT")
    specs = [codec.spec(name) for name in names]
    width = max(s.size for s in specs)
    bodies, ids, extras, payloads = [], [], [], []
    for spec in specs:  # several message types in one call, as the simulator's telemetry makes them
        raw = rng.integers(0, 256, (200, spec.size), dtype=np.uint8)
        for k, cut in enumerate(rng.integers(0, spec.size + 1, 200)):
            raw[k, cut:] = 0  # every truncation, the empty payload too
        records = raw.view(spec.dtype).reshape(200)
        bodies.append(codec.body_rows(spec, records, width))
        ids += [spec.msg_id] * 200
        extras += [spec.crc_extra] * 200
        payloads += [(spec, p) for p in codec.payloads(spec, records)]
    n = len(payloads)
    seq, sysid, compid = (rng.integers(0, 256, n) for _ in range(3))
    incompat = rng.integers(0, 2, n)
    rows, lengths = codec.frame_rows(np.concatenate(bodies), np.array(ids), np.array(extras), seq, sysid, compid,
                                     incompat)
    for k, (spec, body) in enumerate(payloads):
        want = codec.frame(spec, body, int(seq[k]), int(sysid[k]), int(compid[k]), int(incompat[k]))
        assert rows[k, : lengths[k]].tobytes() == want
