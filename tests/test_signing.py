"""MAVLink 2 signing: signed clients work; unsigned, forged and replayed orders do not."""

import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from quad_sitl.mavlink_io.signing import (
    MINUTE,
    Signing,
    key_from_passphrase,
    now_10us,
    read_key_file,
    sign_encoder,
)

from tests.mavlink_harness import Harness

M = mavlink
KEY = key_from_passphrase("correct horse battery staple")


def signed_harness(tmp_path=None, **kw):
    clock = tmp_path / "clock" if tmp_path else None
    h = Harness(signing=Signing(KEY, clock), **kw)
    sign_encoder(h.client, KEY, 3)
    return h


def test_key_is_the_sha256_of_the_passphrase_as_mavproxy_derives_it(tmp_path):
    import hashlib

    f = tmp_path / "key"
    f.write_text("correct horse battery staple\n")
    assert read_key_file(f) == hashlib.sha256(b"correct horse battery staple").digest() == KEY
    f.write_text("")
    with pytest.raises(ValueError, match="empty"):
        read_key_file(f)


def test_signed_commands_work_and_the_vehicle_signs_its_output():
    h = signed_harness()
    assert h.command(176, 1, 4)[0].result == 0
    assert h.command(400, 1)[0].result == 0
    for _ in range(500):
        h.vehicle.tick()
    raw = bytes(h.link.out)
    msgs = h.received()
    assert msgs and all(m.get_msgbuf()[2] & 0x01 for m in msgs)  # signed flag on every frame
    assert KEY not in raw and KEY.hex().encode() not in raw


def test_unsigned_state_changes_are_rejected_and_counted_reads_are_not():
    h = signed_harness()
    plain = M.MAVLink(None, srcSystem=250, srcComponent=190)
    for msg in (plain.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0),
                plain.param_set_encode(1, 1, b"POS_X_KP", 20.0, 9),
                plain.set_mode_encode(1, 1, 4),
                plain.set_position_target_local_ned_encode(0, 1, 1, 1, 2552, 1, 0, -5, 0, 0, 0,
                                                           0, 0, 0, 0, 0)):  # fmt: skip
        h.send_bytes(msg.pack(plain))
    msgs = h.received()
    assert not [m for m in msgs if m.get_type() in ("COMMAND_ACK", "PARAM_VALUE")]
    assert not h.fc.armed and h.fc.params["POS_X_KP"] == 13.0
    assert h.vehicle.signing.counters["unsigned_rejected"] == 4
    assert any("unsigned (signing is on)" in t for t in h.texts(msgs))
    h.send_bytes(plain.param_request_read_encode(1, 1, b"POS_X_KP", -1).pack(plain))
    assert h.received("PARAM_VALUE")  # a ground station without the key can still watch


def test_forged_and_replayed_messages_are_rejected():
    h = signed_harness()
    forger = M.MAVLink(None, srcSystem=255, srcComponent=190)
    sign_encoder(forger, key_from_passphrase("wrong"), 3)
    h.send_bytes(forger.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(forger))
    assert not h.received("COMMAND_ACK") and h.vehicle.signing.counters["bad_signature"] == 1
    frame = h.client.command_long_encode(1, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0).pack(h.client)
    h.send_bytes(frame)
    assert h.received("COMMAND_ACK")[0].result == 0
    h.send_bytes(frame)  # the very same bytes again
    assert not h.received("COMMAND_ACK") and h.vehicle.signing.counters["replayed"] == 1
    # a forged frame with a huge timestamp does not lock the real client out
    forger.signing.timestamp = h.client.signing.timestamp + 10**9
    h.send_bytes(forger.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(forger))
    assert h.command(400, 1)[0].result == 0


def test_a_new_stream_must_be_within_a_minute_of_the_vehicle_clock():
    h = signed_harness()
    old = M.MAVLink(None, srcSystem=7, srcComponent=190)
    sign_encoder(old, KEY, 1, now_10us() - 2 * MINUTE)
    h.send_bytes(old.command_long_encode(1, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0).pack(old))
    assert not h.received("COMMAND_ACK")
    recent = M.MAVLink(None, srcSystem=8, srcComponent=190)
    sign_encoder(recent, KEY, 1, now_10us() - MINUTE // 2)
    h.send_bytes(recent.command_long_encode(1, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0).pack(recent))
    assert h.received("COMMAND_ACK")[0].result == 0


def test_signing_clock_survives_restarts(tmp_path):
    clock = tmp_path / "clock"
    a = Signing(KEY, clock)
    a.timestamp = now_10us() + 50 * MINUTE  # a clock ahead of the wall clock, as after replies
    a.save()
    time.sleep(0.01)
    b = Signing(KEY, clock)
    assert b.timestamp >= a.timestamp
    assert "key" not in repr(b).lower() or KEY.hex() not in repr(b)


@pytest.mark.slow
def test_forged_replayed_and_unsigned_orders_over_udp(tmp_path):
    from quad_sitl.tools.selftest import forgeries

    s = forgeries(tmp_path, n=20)
    assert s["genuine_accepted"] == 1
    assert s["alive_after_forged"] and s["alive_after_replayed"] and s["alive_after_unsigned"]
    assert s["forged_rejected"] == s["replayed_rejected"] == s["unsigned_rejected"] == 20
