"""The mission protocol in memory: uploads, downloads and their ack codes, as ArduPilot's."""

import math

import pytest
from quad_sitl.autopilot.mission import Item
from quad_sitl.mavlink_io import identity
from quad_sitl.mavlink_io.frames import Home

from tests.mavlink_harness import Harness, M

MISSION, FENCE, RALLY = (
    M.MAV_MISSION_TYPE_MISSION,
    M.MAV_MISSION_TYPE_FENCE,
    M.MAV_MISSION_TYPE_RALLY,
)
REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT
HOME = Home()


def _only(msgs, kind):
    got = [m for m in msgs if m.get_type() == kind]
    assert len(got) == 1, [m.get_type() for m in msgs]
    return got[0]


def wp(north: float, east: float, alt: float, hold: float = 0.0, command: int = 16) -> Item:
    lat, lon, _ = HOME.geodetic(north, east, 0.0)
    return Item(command, REL, hold, 0.0, 0.0, 0.0, lat, lon, alt)


def takeoff(alt: float) -> Item:
    return Item(22, REL, z=alt)


def item_int(h, seq: int, it: Item, kind: int = MISSION, target=(1, 1)):
    scale = 1e7 if it.frame in (0, 3, 5, 6, 10, 11) else 1e4 if it.frame == 1 else 1.0
    x, y = round(it.x * scale), round(it.y * scale)
    return h.mav.mission_item_int_encode(*target, seq, it.frame, it.command, 0, it.autocontinue,
                                         it.param1, it.param2, it.param3, it.param4, x, y, it.z,
                                         kind)  # fmt: skip


def upload(h, items: list[Item], kind: int = MISSION, as_int: bool = True):
    """The client's side of an upload, answering each request; the messages of the end."""
    lst = [Item(16, 0, x=HOME.lat, y=HOME.lon, z=HOME.alt), *items] if kind == MISSION else items
    h.received()
    h.send(h.mav.mission_count_encode(1, 1, len(lst), kind))
    msgs = h.received()
    for _ in range(len(lst) + 1):
        req = [m for m in msgs if m.get_type() == "MISSION_REQUEST"]
        if not req:
            return msgs
        seq = req[-1].seq
        assert req[-1].mission_type == kind
        it = lst[seq]
        if as_int:
            h.send(item_int(h, seq, it, kind))
        else:
            h.send(h.mav.mission_item_encode(1, 1, seq, it.frame, it.command, 0, 1, it.param1,
                                             it.param2, it.param3, it.param4, it.x, it.y, it.z,
                                             kind))  # fmt: skip
        msgs = h.received()
    return msgs


def download(h, kind: int = MISSION) -> list:
    h.received()
    h.send(h.mav.mission_request_list_encode(1, 1, kind))
    n = _only(h.received(), "MISSION_COUNT").count
    out = []
    for seq in range(n):
        h.send(h.mav.mission_request_int_encode(1, 1, seq, kind))
        out.append(_only(h.received(), "MISSION_ITEM_INT"))
    return out


def test_download_is_home_at_sequence_0_in_both_item_encodings():
    h = Harness()
    h.received()
    h.send(h.mav.mission_request_list_encode(1, 1, MISSION))
    count = _only(h.received(), "MISSION_COUNT")
    assert (count.count, count.mission_type) == (1, MISSION)
    assert (count.target_system, count.target_component) == (255, 190)  # the asker
    h.send(h.mav.mission_request_int_encode(1, 1, 0, MISSION))
    item = _only(h.received(), "MISSION_ITEM_INT")
    assert (item.seq, item.frame, item.command) == (0, M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT)
    assert (item.x, item.y) == (round(HOME.lat * 1e7), round(HOME.lon * 1e7))
    assert item.z == pytest.approx(HOME.alt)
    h.send(h.mav.mission_request_encode(1, 1, 0, MISSION))  # the deprecated float form
    old = _only(h.received(), "MISSION_ITEM")
    assert (old.x, old.y) == (pytest.approx(HOME.lat), pytest.approx(HOME.lon))
    h.send(h.mav.mission_ack_encode(1, 1, M.MAV_MISSION_ACCEPTED, MISSION))  # the client's end
    assert not [m for m in h.received() if m.get_type().startswith("MISSION_ACK")]


def test_fence_and_rally_are_held_and_claimed():
    h = Harness()
    h.received()
    for kind in (FENCE, RALLY):
        h.send(h.mav.mission_request_list_encode(1, 1, kind))
        count = _only(h.received(), "MISSION_COUNT")
        assert (count.count, count.mission_type) == (0, kind)
    assert identity.CAPABILITIES & M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert identity.CAPABILITIES & M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    assert identity.CAPABILITIES & M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY


def test_bad_requests_get_a_specific_ack_and_change_nothing():
    h = Harness()
    h.received()
    for msg, result in (
        (h.mav.mission_request_int_encode(1, 1, 1, MISSION), M.MAV_MISSION_INVALID_SEQUENCE),
        (h.mav.mission_request_int_encode(1, 1, 0, FENCE), M.MAV_MISSION_INVALID_SEQUENCE),
        (h.mav.mission_request_encode(1, 1, 65535, MISSION), M.MAV_MISSION_INVALID_SEQUENCE),
        (h.mav.mission_request_list_encode(1, 1, 7), M.MAV_MISSION_UNSUPPORTED),
        (h.mav.mission_clear_all_encode(1, 1, 9), M.MAV_MISSION_UNSUPPORTED),
        (h.mav.mission_count_encode(1, 1, 3, 7), M.MAV_MISSION_UNSUPPORTED),
    ):
        h.send(msg)
        ack = _only(h.received(), "MISSION_ACK")
        assert ack.type == result, msg
    h.send(h.mav.mission_request_list_encode(2, 1, MISSION))  # another vehicle's
    assert not h.received("MISSION_COUNT")
    h.send(h.mav.mission_request_list_encode(1, 1, MISSION))
    assert _only(h.received(), "MISSION_COUNT").count == 1


def test_upload_with_requests_then_download_gives_the_mission_back():
    h = Harness()
    items = [takeoff(10.0), wp(20.0, 5.0, 12.0, hold=2.0), Item(21, REL)]
    msgs = upload(h, items)
    ack = _only(msgs, "MISSION_ACK")
    assert (ack.type, ack.mission_type) == (M.MAV_MISSION_ACCEPTED, MISSION)
    assert (ack.target_system, ack.target_component) == (255, 190)
    assert "Flight plan received" in h.texts(msgs)
    got = download(h)
    assert len(got) == 4 and got[0].frame == M.MAV_FRAME_GLOBAL  # home replaced at 0
    assert [m.command for m in got[1:]] == [22, 16, 21]
    assert got[2].x == round(items[1].x * 1e7) and got[2].param1 == 2.0 and got[2].z == 12.0
    assert got[1].current == 1  # the item AUTO would start from
    mc = [m for m in h.run(1.1) if m.get_type() == "MISSION_CURRENT"][-1]
    assert (mc.seq, mc.total) == (1, 3)


def test_upload_answered_with_the_float_item_form():
    h = Harness()
    assert _only(upload(h, [takeoff(5.0), wp(3.0, 0.0, 5.0)], as_int=False),
                 "MISSION_ACK").type == M.MAV_MISSION_ACCEPTED  # fmt: skip
    got = download(h)
    # MISSION_ITEM carries degrees as float32: about 4e-6 deg (0.4 m) at this latitude
    assert got[2].x == pytest.approx(round(wp(3.0, 0.0, 5.0).x * 1e7), abs=40)


def test_request_is_repeated_after_a_second_and_the_upload_times_out_keeping_the_old():
    h = Harness()
    upload(h, [takeoff(5.0)])
    h.send(h.mav.mission_count_encode(1, 1, 3, MISSION))
    assert _only(h.received(), "MISSION_REQUEST").seq == 0
    h.send(item_int(h, 0, Item(16, 0)))
    assert _only(h.received(), "MISSION_REQUEST").seq == 1
    msgs = h.run(1.05)
    assert [m.seq for m in msgs if m.get_type() == "MISSION_REQUEST"] == [1]  # asked again
    msgs = h.run(7.5)
    ack = _only(msgs, "MISSION_ACK")
    assert ack.type == M.MAV_MISSION_OPERATION_CANCELLED
    assert "Mission upload timeout" in h.texts(msgs)
    assert [m.command for m in download(h)[1:]] == [22]  # the old mission, whole
    h.send(item_int(h, 1, takeoff(5.0)))  # an item after the end: ERROR
    assert _only(h.received(), "MISSION_ACK").type == M.MAV_MISSION_ERROR


def test_timeout_needs_both_clocks_so_a_fast_simulation_waits_for_the_client():
    wall = [0.0]
    h = Harness(wall_clock=lambda: wall[0])
    h.received()
    h.send(h.mav.mission_count_encode(1, 1, 2, MISSION))
    h.run(20.0)  # 20 s simulated, no wall time: still waiting
    assert not h.received("MISSION_ACK")
    wall[0] = 8.5
    assert _only(h.run(0.2), "MISSION_ACK").type == M.MAV_MISSION_OPERATION_CANCELLED


BAD_ITEMS = [
    (Item(16, REL, math.inf, 0, 0, 0, HOME.lat, HOME.lon, 5), M.MAV_MISSION_INVALID_PARAM1),
    (Item(16, REL, math.nan, 0, 0, 0, HOME.lat, HOME.lon, 5), M.MAV_MISSION_INVALID_PARAM1),
    (Item(16, REL, 0, 0, math.nan, 0, HOME.lat, HOME.lon, 5), M.MAV_MISSION_INVALID_PARAM3),
    (Item(19, REL, 5, 0, 0, math.nan, HOME.lat, HOME.lon, 5), M.MAV_MISSION_INVALID_PARAM4),
    (Item(16, REL, 0, 0, 0, 0, 91.0, HOME.lon, 5), M.MAV_MISSION_INVALID_PARAM5_X),
    (Item(16, REL, 0, 0, 0, 0, HOME.lat, 181.0, 5), M.MAV_MISSION_INVALID_PARAM6_Y),
    (Item(16, REL, 0, 0, 0, 0, HOME.lat, HOME.lon, 1e7), M.MAV_MISSION_INVALID_PARAM7),
    (Item(16, REL, 0, 0, 0, 0, HOME.lat, HOME.lon, math.inf), M.MAV_MISSION_INVALID_PARAM7),
    (Item(9999, REL, 0, 0, 0, 0, HOME.lat, HOME.lon, 5), M.MAV_MISSION_UNSUPPORTED),
    (Item(16, 10, 0, 0, 0, 0, HOME.lat, HOME.lon, 5), M.MAV_MISSION_UNSUPPORTED_FRAME),
    # issue 25, item 5: LOCAL_NED was stored; ArduPilot's upload refuses it
    (Item(16, M.MAV_FRAME_LOCAL_NED, x=10.0, y=5.0, z=-5.0), M.MAV_MISSION_UNSUPPORTED_FRAME),
]


@pytest.mark.parametrize("bad, code", BAD_ITEMS)
def test_a_bad_item_gets_arduPilots_code_and_the_old_mission_flies_on(bad, code):
    h = Harness()
    upload(h, [takeoff(5.0), wp(1.0, 0.0, 5.0)])
    msgs = upload(h, [takeoff(7.0), bad, wp(2.0, 0.0, 5.0)])
    ack = _only(msgs, "MISSION_ACK")
    assert ack.type == code
    assert any("Mission item 2 refused" in t for t in h.texts(msgs))
    got = download(h)
    assert [m.command for m in got[1:]] == [22, 16] and got[1].z == 5.0


def test_nan_yaw_is_as_it_is_in_waypoint_takeoff_and_land():
    h = Harness()
    items = [Item(22, REL, 0, 0, 0, math.nan, 0, 0, 5), wp(1.0, 0.0, 5.0),
             Item(21, REL, 0, 0, 0, math.nan, 0, 0, 0)]  # fmt: skip
    items[1] = Item(16, REL, 0, 0, 0, math.nan, items[1].x, items[1].y, 5)
    assert _only(upload(h, items), "MISSION_ACK").type == M.MAV_MISSION_ACCEPTED


def test_capacity_second_uploader_and_wrong_sequence():
    h = Harness()
    h.received()
    h.send(h.mav.mission_count_encode(1, 1, 1002, MISSION))  # 1000 items and home hold
    msgs = h.received()
    assert _only(msgs, "MISSION_ACK").type == M.MAV_MISSION_NO_SPACE
    assert any("holds 1001" in t for t in h.texts(msgs))
    h.send(h.mav.mission_count_encode(1, 1, 201, FENCE))
    assert _only(h.received(), "MISSION_ACK").type == M.MAV_MISSION_NO_SPACE
    h.send(h.mav.mission_count_encode(1, 1, 3, MISSION))
    assert _only(h.received(), "MISSION_REQUEST").seq == 0
    other = M.MAVLink(None, srcSystem=250, srcComponent=1)
    h.send_bytes(other.mission_count_encode(1, 1, 2, MISSION).pack(other))
    msgs = h.received()
    ack = _only(msgs, "MISSION_ACK")
    assert ack.type == M.MAV_MISSION_DENIED and ack.target_system == 250
    h.send_bytes(other.mission_item_int_encode(1, 1, 0, 0, 16, 0, 1, 0, 0, 0, 0, 0, 0, 0,
                                               MISSION).pack(other))  # fmt: skip
    assert _only(h.received(), "MISSION_ACK").type == M.MAV_MISSION_DENIED
    h.send(item_int(h, 0, Item(16, 0)))
    h.received()
    h.send(item_int(h, 2, takeoff(5.0)))  # 1 is next
    assert _only(h.received(), "MISSION_ACK").type == M.MAV_MISSION_INVALID_SEQUENCE
    h.send(item_int(h, 1, takeoff(5.0)))  # the transfer goes on
    assert _only(h.received(), "MISSION_REQUEST").seq == 2
    h.send(item_int(h, 2, wp(1, 1, 5)))
    assert _only(h.received(), "MISSION_ACK").type == M.MAV_MISSION_ACCEPTED


def test_a_client_cancelling_its_upload_changes_nothing():
    h = Harness()
    upload(h, [takeoff(5.0)])
    h.send(h.mav.mission_count_encode(1, 1, 4, MISSION))
    h.send(item_int(h, 0, Item(16, 0)))
    h.send(item_int(h, 1, takeoff(9.0)))
    h.send(h.mav.mission_ack_encode(1, 1, M.MAV_MISSION_OPERATION_CANCELLED, MISSION))
    h.received()
    assert [m.z for m in download(h)[1:]] == [5.0]
    h.send(item_int(h, 2, wp(1, 1, 5)))  # the upload has ended
    assert _only(h.received(), "MISSION_ACK").type == M.MAV_MISSION_ERROR


def test_count_zero_and_clear_all_empty_the_list():
    h = Harness()
    upload(h, [takeoff(5.0)])
    upload(h, [Item(5100, 0, x=HOME.lat, y=HOME.lon)], RALLY)
    h.send(h.mav.mission_count_encode(1, 1, 0, RALLY))
    assert _only(h.received(), "MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    assert h.fc.mission.rally == []
    h.send(h.mav.mission_clear_all_encode(1, 1, M.MAV_MISSION_TYPE_ALL))
    assert _only(h.received(), "MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    assert len(download(h)) == 1  # home stays


def test_lists_are_stored_and_load_at_the_next_start(tmp_path):
    h = Harness(state_dir=tmp_path)
    nan_yaw = Item(16, REL, 1.0, 0, 0, math.nan, *wp(4.0, 2.0, 6.0).params[4:])
    upload(h, [takeoff(6.0), nan_yaw])
    fence = [Item(5003, 0, 0.0, 0, 0, 0, HOME.lat, HOME.lon, 0)]
    fence[0] = Item(5003, 0, 50.0, 0, 0, 0, HOME.lat, HOME.lon, 0)  # inclusion circle, 50 m
    assert _only(upload(h, fence, FENCE), "MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    files = sorted(p.name for p in tmp_path.iterdir())
    assert "quad-sitl-sys1.mission" in files and "quad-sitl-sys1.fence" in files
    assert (tmp_path / "quad-sitl-sys1.mission").read_text().startswith("QGC WPL 110")
    again = Harness(state_dir=tmp_path)
    assert [it.command for it in again.fc.mission.items] == [22, 16]
    assert again.fc.mission.items[1].param1 == 1.0
    assert math.isnan(again.fc.mission.items[1].param4)  # "as it is", kept as NaN
    assert again.fc.fence.circles_in and again.fc.fence.circles_in[0][2] == 50.0
    # a second upload keeps the first as the backup
    upload(again, [takeoff(8.0)])
    assert (tmp_path / "quad-sitl-sys1.mission.bak").exists()


def test_a_list_that_cannot_be_stored_is_not_accepted_and_the_old_flies_on(tmp_path):
    h = Harness(state_dir=tmp_path)
    upload(h, [takeoff(5.0)])
    path = tmp_path / "quad-sitl-sys1.mission"
    path.unlink()
    path.mkdir()  # the rename onto it fails, as a full or read-only disk would fail it
    msgs = upload(h, [takeoff(9.0)])
    assert _only(msgs, "MISSION_ACK").type == M.MAV_MISSION_ERROR
    assert any("Mission not stored" in t for t in h.texts(msgs))
    assert h.fc.mission.items[0].z == 5.0
    assert not list(tmp_path.glob(".quad-sitl-sys1.mission.*"))  # no temporary file left


def test_write_partial_list_replaces_items_in_place():
    h = Harness()
    upload(h, [takeoff(5.0), wp(1, 0, 5), wp(2, 0, 5), wp(3, 0, 5)])
    h.send(h.mav.mission_write_partial_list_encode(1, 1, 2, 3, MISSION))
    assert _only(h.received(), "MISSION_REQUEST").seq == 2
    h.send(item_int(h, 2, wp(10, 0, 7)))
    assert _only(h.received(), "MISSION_REQUEST").seq == 3
    h.send(item_int(h, 3, wp(11, 0, 8)))
    assert _only(h.received(), "MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    assert [m.z for m in download(h)[1:]] == [5.0, 7.0, 8.0, 5.0]
    h.send(h.mav.mission_write_partial_list_encode(1, 1, 3, 9, MISSION))
    assert _only(h.received(), "MISSION_ACK").type == M.MAV_MISSION_ERROR


def test_set_current_moves_the_pointer_and_echoes_mission_current():
    h = Harness()
    upload(h, [takeoff(5.0), wp(1, 0, 5), wp(2, 0, 5)])
    h.send(h.mav.mission_set_current_encode(1, 1, 3))
    mc = _only(h.received(), "MISSION_CURRENT")
    assert mc.seq == 3
    acks = h.command(M.MAV_CMD_DO_SET_MISSION_CURRENT, 2)
    assert acks[0].result == M.MAV_RESULT_ACCEPTED and h.fc.mission.current == 2
    assert h.command(M.MAV_CMD_DO_SET_MISSION_CURRENT, 9)[0].result == M.MAV_RESULT_DENIED
    h.run(1.1)  # the same refusal text is said at most once a second
    h.received()
    h.send(h.mav.mission_set_current_encode(1, 1, 9))
    msgs = h.received()
    assert _only(msgs, "MISSION_CURRENT").seq == 2  # refused: the pointer stays
    assert any("not in the mission" in t for t in h.texts(msgs))


def test_guided_goto_by_mission_item_current_2_and_altitude_by_3():
    h = Harness()
    h.take_off(5.0)
    target = wp(6.0, -3.0, 8.0)
    h.send(h.mav.mission_item_int_encode(1, 1, 0, REL, 16, 2, 1, 0, 0, 0, 0,
                                         round(target.x * 1e7), round(target.y * 1e7), 8.0,
                                         MISSION))  # fmt: skip
    assert _only(h.received(), "MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    h.run(8.0)
    x = h.fc.state
    assert (x[0], -x[1], x[2]) == pytest.approx((6.0, -3.0, 8.0), abs=0.1)
    h.send(h.mav.mission_item_int_encode(1, 1, 0, REL, 16, 3, 1, 0, 0, 0, 0, 0, 0, 4.0,
                                         MISSION))  # fmt: skip
    assert _only(h.received(), "MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    h.run(6.0)
    x = h.fc.state
    assert (x[0], -x[1], x[2]) == pytest.approx((6.0, -3.0, 4.0), abs=0.1)
    assert not h.fc.mission.items  # a go-to is not stored


def _vertex(command: int, count: int, north: float, east: float) -> Item:
    lat, lon, _ = HOME.geodetic(north, east, 0.0)
    return Item(command, 0, float(count), x=lat, y=lon)


SQUARE = [_vertex(5001, 4, n, e) for n, e in ((-50, -50), (-50, 50), (50, 50), (50, -50))]
DEGENERATE_FENCES = [
    ([_vertex(5001, 2, -50, 0), _vertex(5001, 2, 50, 0)], "Invalid vertex count (2)"),
    (SQUARE[:3], "Incorrect item count"),  # says 4 vertices, gives 3
    ([*SQUARE[:2], _vertex(5001, 3, 50, 50), SQUARE[3]], "Unexpected vertex count want=4 got=3"),
    ([*SQUARE[:2], _vertex(5002, 4, 50, 50), SQUARE[3]], "Received incorrect vertex type"),
    ([*SQUARE[:3], Item(5003, 0, 30.0, x=HOME.lat, y=HOME.lon)], "Received incorrect type"),
    ([Item(5003, 0, 0.0, x=HOME.lat, y=HOME.lon)], "Non-positive circle radius"),
]


@pytest.mark.parametrize("fence, said", DEGENERATE_FENCES)
def test_a_degenerate_fence_is_refused_and_the_old_one_kept(fence, said):
    """Issue 25, item 3: a 2-vertex polygon or a vertex count that does not match its items
    was accepted, after which home counted as outside and arming was refused for ever."""
    h = Harness({"FENCE_ENABLE": 1, "FENCE_TYPE": 4})
    assert _only(upload(h, SQUARE, FENCE), "MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    msgs = upload(h, fence, FENCE)
    assert _only(msgs, "MISSION_ACK").type == M.MAV_MISSION_ERROR
    assert any(t.startswith(said) for t in h.texts(msgs))
    assert len(h.fc.mission.fence) == 4 and len(h.fc.fence.inclusion) == 1  # the square
    assert h.command(176, 1, 4)[0].result == M.MAV_RESULT_ACCEPTED
    assert h.command(400, 1)[0].result == M.MAV_RESULT_ACCEPTED  # home is inside it
