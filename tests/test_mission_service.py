"""The mission protocol state machine alone (sim_vehicle/mission_service.py): no autopilot, no I/O."""

from __future__ import annotations

import pytest

from flock_mav.protocol.dialect import mavlink as M
from sim_vehicle import mission_service as ms

GCS = (255, 190)
OTHER = (250, 1)
REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def wp(seq: int, command: int = M.MAV_CMD_NAV_WAYPOINT, frame: int = REL, x: int = 1, y: int = 1) -> ms.MissionItem:
    return ms.MissionItem(seq, frame, command, x=x, y=y, z=10.0)


def names(outs: list[ms.Out]) -> list[tuple[str, int]]:
    return [(o.name, o.fields.get("seq", o.fields.get("type"))) for o in outs]


def test_upload_requests_each_item_then_acks():
    p = ms.MissionProtocol()
    assert names(p.on_count(3, ms.MISSION, GCS, 0)) == [("MISSION_REQUEST_INT", 0)]
    assert names(p.on_item(wp(0), ms.MISSION, GCS, 1)) == [("MISSION_REQUEST_INT", 1)]
    assert p.on_item(wp(0), ms.MISSION, GCS, 2) == []  # a duplicate: ignored, the request stands
    assert p.on_item(wp(2), ms.MISSION, OTHER, 2) == []  # another station's item mid-upload: ignored
    assert names(p.on_item(wp(1), ms.MISSION, GCS, 3)) == [("MISSION_REQUEST_INT", 2)]
    out = p.on_item(wp(2), ms.MISSION, GCS, 4)
    assert names(out) == [("MISSION_ACK", M.MAV_MISSION_ACCEPTED)] and out[0].to == GCS
    assert p.count == 3 and not p.uploading and p.version == 1
    assert p.items[0].command == M.MAV_CMD_NAV_WAYPOINT and p.items[0].x == 0  # home kept, not the upload's item 0


def test_refusals():
    p = ms.MissionProtocol()
    assert names(p.on_item(wp(0), ms.MISSION, GCS, 0)) == [("MISSION_ACK", M.MAV_MISSION_ERROR)]  # no upload
    assert names(p.on_count(ms.MAX_ITEMS + 1, ms.MISSION, GCS, 0)) == [("MISSION_ACK", M.MAV_MISSION_NO_SPACE)]
    out = p.on_count(2, M.MAV_MISSION_TYPE_RALLY, GCS, 0)
    assert names(out) == [("MISSION_ACK", M.MAV_MISSION_UNSUPPORTED)]
    assert out[0].fields["mission_type"] == M.MAV_MISSION_TYPE_RALLY
    p.on_count(2, ms.MISSION, GCS, 0)
    p.on_item(wp(0), ms.MISSION, GCS, 0)
    bad = p.on_item(wp(1, frame=M.MAV_FRAME_LOCAL_NED), ms.MISSION, GCS, 0)
    assert names(bad) == [("MISSION_ACK", M.MAV_MISSION_UNSUPPORTED_FRAME)] and p.count == 1 and not p.uploading


@pytest.mark.parametrize(("item", "result"), [
    (wp(1), M.MAV_MISSION_ACCEPTED),
    (wp(1, M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_FRAME_MISSION), M.MAV_MISSION_ACCEPTED),
    (wp(1, M.MAV_CMD_NAV_LOITER_UNLIM), M.MAV_MISSION_UNSUPPORTED),
    (wp(1, M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_MISSION), M.MAV_MISSION_UNSUPPORTED_FRAME),
    (wp(1, x=900_000_001), M.MAV_MISSION_INVALID_PARAM5_X),
    (wp(1, y=-1_800_000_001), M.MAV_MISSION_INVALID_PARAM6_Y),
])
def test_check_item(item, result):
    assert ms.check_item(item) == result


def test_resend_then_cancel_on_silence():
    p = ms.MissionProtocol()
    p.on_count(2, ms.MISSION, GCS, 0)
    assert p.tick(ms.RESEND_US - 1) == []
    assert names(p.tick(ms.RESEND_US)) == [("MISSION_REQUEST_INT", 0)]
    assert names(p.tick(ms.UPLOAD_TIMEOUT_US + 1)) == [("MISSION_ACK", M.MAV_MISSION_OPERATION_CANCELLED)]
    assert not p.uploading and p.tick(ms.UPLOAD_TIMEOUT_US * 2) == []


def test_download_clear_and_current():
    p = ms.MissionProtocol()
    p.on_count(2, ms.MISSION, GCS, 0)
    p.on_item(wp(0), ms.MISSION, GCS, 0)
    p.on_item(wp(1), ms.MISSION, GCS, 0)
    assert p.on_request_list(ms.MISSION, GCS)[0].fields["count"] == 2
    assert p.on_request_list(M.MAV_MISSION_TYPE_FENCE, GCS)[0].fields["count"] == 0
    item = p.on_request(1, ms.MISSION, GCS)[0]
    assert (item.name, item.fields["seq"], item.fields["x"]) == ("MISSION_ITEM_INT", 1, 1)
    legacy = p.on_request(1, ms.MISSION, GCS, legacy=True)[0]
    assert legacy.name == "MISSION_ITEM" and legacy.fields["x"] == pytest.approx(1e-7)
    assert names(p.on_request(2, ms.MISSION, GCS)) == [("MISSION_ACK", M.MAV_MISSION_INVALID_SEQUENCE)]
    assert not p.valid_current(0) and p.valid_current(1) and not p.valid_current(2)
    assert names(p.on_clear_all(ms.MISSION, GCS)) == [("MISSION_ACK", M.MAV_MISSION_ACCEPTED)] and p.count == 1
