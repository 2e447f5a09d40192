"""MAVLink 2 message signing: the key, the vehicle's signing clock, and the checks on input.

- Key: the SHA-256 of a passphrase read from a file, as MAVProxy's ``signing key`` derives
  it. It is never sent, printed or logged.
- Output: every link signs what it sends (pymavlink's ``setup_signing`` on each encoder).
- Input: a message that would change state (commands, setpoints, PARAM_SET, mode changes)
  must carry a valid signature; unsigned ones are rejected and counted. Read-only traffic
  (heartbeats, parameter and mission reads, stream requests) is accepted unsigned so a
  ground station without the key can still watch. A signed message with a bad signature is
  rejected whatever it is.
- Replay: timestamps must grow per (link, link id, system, component). A stream not seen
  before is accepted only if its timestamp is within a minute of the vehicle's signing
  clock. The signature is checked before any timestamp is recorded, so a forged message
  cannot move a stream's clock. (pymavlink's own check records it first.)
- The signing clock (10 µs units since 2015-01-01) is the largest of: the wall clock, the
  largest timestamp accepted, and the value saved in the state directory, which is written
  every few seconds and at exit so the clock survives restarts, as the MAVLink C library
  and ArduPilot keep theirs.
"""

from __future__ import annotations

import hashlib
import os
import time
from pathlib import Path

from quad_sitl.sitl.errors import InputError

EPOCH_2015 = 1420070400  # s, Unix time of 2015-01-01
MINUTE = 60 * 100_000  # in 10 µs units
UNSIGNED_OK = {"HEARTBEAT", "PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "REQUEST_DATA_STREAM",
               "FILE_TRANSFER_PROTOCOL", "RADIO_STATUS", "MISSION_REQUEST_LIST",
               "MISSION_REQUEST_INT", "MISSION_REQUEST"}  # fmt: skip
SAVE_PERIOD_S = 5.0


def key_from_passphrase(passphrase: str) -> bytes:
    return hashlib.sha256(passphrase.encode("ascii")).digest()


def read_key_file(path: str | Path) -> bytes:
    path = Path(path)
    try:
        passphrase = path.read_text().strip()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"signing key file {path} cannot be read: {exc}") from None
    if not passphrase:
        raise InputError(f"signing key file {path} is empty")
    try:
        return key_from_passphrase(passphrase)
    except UnicodeEncodeError:
        raise InputError(f"signing key file {path}: the passphrase must be ASCII") from None


def now_10us() -> int:
    return int((time.time() - EPOCH_2015) * 100_000)


def sign_encoder(mav, key: bytes, link_id: int, timestamp: int | None = None) -> None:
    """Make a pymavlink ``MAVLink`` encoder sign what it packs (what ``mavutil``'s
    ``setup_signing`` does on a connection)."""
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.link_id = link_id & 0xFF
    mav.signing.timestamp = now_10us() if timestamp is None else timestamp


class Signing:
    def __init__(self, key: bytes, clock_file: Path | None = None) -> None:
        if len(key) != 32:
            raise ValueError("a MAVLink signing key has 32 bytes")
        self._key = key
        self.clock_file = clock_file
        self.timestamp = max(now_10us(), self._load_clock())
        self._streams: dict[tuple[int, int, int, int], int] = {}
        self.counters = {"unsigned_rejected": 0, "bad_signature": 0, "replayed": 0,
                         "accepted": 0}  # fmt: skip
        self._saved_at = 0.0

    def __repr__(self) -> str:  # never show the key
        return f"Signing(timestamp={self.timestamp}, streams={len(self._streams)})"

    def setup_link(self, mav, link_id: int) -> None:
        """Sign everything this encoder packs."""
        sign_encoder(mav, self._key, link_id, self.timestamp)

    def check(self, msg, link_index: int) -> str | None:
        """Why ``msg`` must be rejected, or None if it may be handled."""
        buf = bytes(msg.get_msgbuf())
        signed = len(buf) > 13 and buf[0] == 0xFD and buf[2] & 0x01
        if not signed:
            if msg.get_type() in UNSIGNED_OK:
                return None
            self.counters["unsigned_rejected"] += 1
            return "unsigned"
        digest = hashlib.sha256(self._key + buf[:-6]).digest()[:6]
        if digest != buf[-6:]:
            self.counters["bad_signature"] += 1
            return "bad signature"
        link_id = buf[-13]
        stamp = int.from_bytes(buf[-12:-6], "little")
        stream = (link_index, link_id, msg.get_srcSystem(), msg.get_srcComponent())
        last = self._streams.get(stream)
        if last is not None and stamp <= last:
            self.counters["replayed"] += 1
            return "replayed"
        if last is None and stamp + MINUTE < self.timestamp:
            self.counters["replayed"] += 1
            return "stale new stream"
        self._streams[stream] = stamp
        self.timestamp = max(self.timestamp, stamp)
        self.counters["accepted"] += 1
        return None

    def tick(self, links) -> None:
        """Keep the clock moving with the wall clock, on the links too, and save it now and
        then."""
        self.timestamp = max(self.timestamp, now_10us())
        for link in links:
            sig = link.mav.signing
            sig.timestamp = max(sig.timestamp, self.timestamp)
        if time.monotonic() - self._saved_at > SAVE_PERIOD_S:
            self.save()

    def save(self) -> None:
        self._saved_at = time.monotonic()
        if self.clock_file is None:
            return
        tmp = self.clock_file.with_name(self.clock_file.name + ".tmp")
        try:
            tmp.write_text(str(self.timestamp))
            os.replace(tmp, self.clock_file)
        except OSError:
            pass  # a clock that cannot be saved still runs; the wall clock bounds it below

    def _load_clock(self) -> int:
        if self.clock_file is None or not self.clock_file.exists():
            return 0
        try:
            return int(self.clock_file.read_text().strip())
        except (OSError, ValueError):
            return 0
