"""The mission protocol: home as an ArduPilot-style one-item mission, uploads refused."""

import pytest
from quad_sitl.mavlink_io import identity
from quad_sitl.mavlink_io.frames import Home

from tests.mavlink_harness import Harness, M

MISSION, FENCE, RALLY = (
    M.MAV_MISSION_TYPE_MISSION,
    M.MAV_MISSION_TYPE_FENCE,
    M.MAV_MISSION_TYPE_RALLY,
)


def _only(msgs, kind):
    got = [m for m in msgs if m.get_type() == kind]
    assert len(got) == 1, [m.get_type() for m in msgs]
    return got[0]


def test_download_is_home_at_sequence_0_in_both_item_encodings():
    h = Harness()
    h.received()
    h.send(h.mav.mission_request_list_encode(1, 1, MISSION))
    count = _only(h.received(), "MISSION_COUNT")
    assert (count.count, count.mission_type) == (1, MISSION)
    assert (count.target_system, count.target_component) == (255, 190)  # the asker
    home = Home()
    h.send(h.mav.mission_request_int_encode(1, 1, 0, MISSION))
    item = _only(h.received(), "MISSION_ITEM_INT")
    assert (item.seq, item.frame, item.command) == (0, M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT)
    assert (item.x, item.y) == (round(home.lat * 1e7), round(home.lon * 1e7))
    assert item.z == pytest.approx(home.alt)
    h.send(h.mav.mission_request_encode(1, 1, 0, MISSION))  # the deprecated float form
    old = _only(h.received(), "MISSION_ITEM")
    assert (old.x, old.y) == (pytest.approx(home.lat), pytest.approx(home.lon))
    h.send(h.mav.mission_ack_encode(1, 1, M.MAV_MISSION_ACCEPTED, MISSION))  # the client's end
    assert not [m for m in h.received() if m.get_type().startswith("MISSION")]


def test_fence_and_rally_are_empty_and_not_claimed():
    h = Harness()
    h.received()
    for kind in (FENCE, RALLY):
        h.send(h.mav.mission_request_list_encode(1, 1, kind))
        count = _only(h.received(), "MISSION_COUNT")
        assert (count.count, count.mission_type) == (0, kind)
    assert identity.CAPABILITIES & M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert not identity.CAPABILITIES & M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    assert not identity.CAPABILITIES & M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY


def test_bad_requests_get_a_specific_ack_and_change_nothing():
    h = Harness()
    h.received()
    for msg, result in (
        (h.mav.mission_request_int_encode(1, 1, 1, MISSION), M.MAV_MISSION_INVALID_SEQUENCE),
        (h.mav.mission_request_int_encode(1, 1, 0, FENCE), M.MAV_MISSION_INVALID_SEQUENCE),
        (h.mav.mission_request_encode(1, 1, 65535, MISSION), M.MAV_MISSION_INVALID_SEQUENCE),
        (h.mav.mission_request_list_encode(1, 1, 7), M.MAV_MISSION_UNSUPPORTED),
        (h.mav.mission_clear_all_encode(1, 1, 9), M.MAV_MISSION_UNSUPPORTED),
    ):
        h.send(msg)
        ack = _only(h.received(), "MISSION_ACK")
        assert ack.type == result, msg
    h.send(h.mav.mission_request_list_encode(2, 1, MISSION))  # another vehicle's
    assert not h.received("MISSION_COUNT")
    h.send(h.mav.mission_request_list_encode(1, 1, MISSION))
    assert _only(h.received(), "MISSION_COUNT").count == 1


def test_upload_is_refused_with_a_reason_and_clearing_is_accepted():
    h = Harness()
    h.received()
    h.send(h.mav.mission_count_encode(1, 1, 3, MISSION))
    msgs = h.received()
    ack = _only(msgs, "MISSION_ACK")
    assert (ack.type, ack.mission_type) == (M.MAV_MISSION_UNSUPPORTED, MISSION)
    assert any("Missions not supported" in t for t in h.texts(msgs))
    assert not [m for m in msgs if m.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT")]
    h.send(h.mav.mission_item_int_encode(1, 1, 0, 0, 16, 0, 1, 0, 0, 0, 0, 0, 0, 10.0, MISSION))
    assert _only(h.received(), "MISSION_ACK").type == M.MAV_MISSION_UNSUPPORTED
    for msg in (
        h.mav.mission_count_encode(1, 1, 0, MISSION),
        h.mav.mission_clear_all_encode(1, 1, M.MAV_MISSION_TYPE_ALL),
    ):
        h.send(msg)
        assert _only(h.received(), "MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    h.send(h.mav.mission_request_list_encode(1, 1, MISSION))  # home is still there
    assert _only(h.received(), "MISSION_COUNT").count == 1
