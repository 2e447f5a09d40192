"""The vehicle's MAVLink framing (mavlink_io/packer.py) against pymavlink's, byte for byte:
every message class of the dialect with random contents, every message a flying vehicle sends,
and the sequence numbers a ground station counts its losses by."""

import itertools
import random
import struct

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from quad_sitl.mavlink_io import packer

from tests.mavlink_harness import Harness

M = mavlink
CLASSES = sorted({c for c in M.mavlink_map.values()}, key=lambda c: c.id)
INT_RANGES = {
    "int8_t": (-(2**7), 2**7 - 1), "uint8_t": (0, 2**8 - 1),
    "int16_t": (-(2**15), 2**15 - 1), "uint16_t": (0, 2**16 - 1),
    "int32_t": (-(2**31), 2**31 - 1), "uint32_t": (0, 2**32 - 1),
    "int64_t": (-(2**63), 2**63 - 1), "uint64_t": (0, 2**64 - 1),
    "uint8_t_mavlink_version": (0, 2**8 - 1),
}  # fmt: skip


def _value(rng: random.Random, kind: str, n: int):
    def one():
        if kind in ("float", "double"):
            # zeros often: the trailing zeros a MAVLink 2 payload loses are the case to get right
            return 0.0 if rng.random() < 0.3 else rng.uniform(-1e6, 1e6)
        lo, hi = INT_RANGES[kind]
        return 0 if rng.random() < 0.3 else rng.randint(lo, hi)

    if kind == "char":
        length = rng.randint(0, n or 1)
        return bytes(rng.choice(b"abcXYZ019_ ") for _ in range(length))
    return [one() for _ in range(n)] if n else one()


def _random_message(cls, rng: random.Random):
    kinds = dict(zip(cls.fieldnames, cls.fieldtypes, strict=True))
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    return cls(*(_value(rng, kinds[f], lengths[f]) for f in cls.fieldnames))


def _pair(seq: int = 0, sysid: int = 7, comp: int = 1):
    a = M.MAVLink(None, srcSystem=sysid, srcComponent=comp)
    b = M.MAVLink(None, srcSystem=sysid, srcComponent=comp)
    a.seq = b.seq = seq
    return a, b


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.msgname)
def test_every_message_class_with_random_contents_frames_as_pymavlink_frames_it(cls):
    rng = random.Random(cls.id)
    mine, theirs = _pair(seq=rng.randint(0, 255))
    for _ in range(20):
        msg = _random_message(cls, rng)
        try:
            want = msg.pack(theirs)
        except struct.error:  # a value pymavlink cannot pack either (a char array's bytes)
            with pytest.raises(struct.error):
                packer.frame(mine, msg)
            continue
        theirs.seq = (theirs.seq + 1) % 256  # as MAVLink.send, which pack alone does not do
        assert packer.frame(mine, msg) == want
        assert mine.seq == theirs.seq


def test_an_all_zero_payload_keeps_one_byte_as_pymavlink_does():
    mine, theirs = _pair()
    msg = M.MAVLink_system_time_message(0, 0)
    assert packer.payload(msg) == b"\0"
    assert packer.frame(mine, msg) == msg.pack(theirs)


def test_every_message_a_flying_vehicle_sends_is_pymavlinks_bytes_and_counts_its_sequence():
    """A vehicle flown through GUIDED, a mission upload and RTL with every stream asked for
    at 50 Hz: each frame it sent re-framed by pymavlink is the same bytes, and the sequence
    numbers on its link run on without a gap (a ground station counts gaps as losses; they
    were all 0 before this packer, so pymavlink counted 255 lost per message)."""
    h = Harness({"ARMING_CHECK": 0})
    msgs = []

    def order(msg, seconds):
        h.send(msg)
        msgs.extend(h.run(seconds))

    for group in range(13):  # REQUEST_DATA_STREAM, every group at 50 Hz
        order(h.mav.request_data_stream_encode(1, 1, group, 50, 1), 0.01)
    order(h.mav.command_long_encode(1, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0), 0.1)  # GUIDED
    order(h.mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0), 0.1)  # arm
    order(h.mav.command_long_encode(1, 1, 22, 0, 0, 0, 0, 0, 0, 0, 5.0), 3.0)  # take off
    order(h.mav.param_request_list_encode(1, 1), 0.5)
    order(h.mav.command_long_encode(1, 1, 20, 0, 0, 0, 0, 0, 0, 0, 0), 2.0)  # RTL
    kinds = {m.get_type() for m in msgs}
    assert {"ATTITUDE", "GLOBAL_POSITION_INT", "PARAM_VALUE", "COMMAND_ACK", "HEARTBEAT",
            "SYS_STATUS", "STATUSTEXT"} <= kinds, kinds  # fmt: skip
    for m in msgs:
        again = M.MAVLink(None, srcSystem=m.get_srcSystem(), srcComponent=m.get_srcComponent())
        again.seq = m.get_seq()
        assert m.pack(again) == bytes(m.get_msgbuf()), m.get_type()
    seqs = [m.get_seq() for m in msgs]
    assert len(seqs) > 300
    assert all((b - a) % 256 == 1 for a, b in itertools.pairwise(seqs)), seqs[:20]


def test_each_link_counts_its_own_sequence():
    a, b = M.MAVLink(None, srcSystem=1, srcComponent=1), M.MAVLink(None, 1, 1)
    msg = M.MAVLink_heartbeat_message(2, 3, 81, 4, 4, 3)
    body = packer.payload(msg)
    sent_a = [packer.frame(a, msg, body)[4] for _ in range(300)]
    sent_b = [packer.frame(b, msg, body)[4] for _ in range(3)]
    assert sent_a[:3] == [0, 1, 2] and sent_a[255:258] == [255, 0, 1]
    assert sent_b == [0, 1, 2]
