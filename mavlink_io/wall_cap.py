"""The flood guard on telemetry: each stream's sends per wall second, as a token bucket.

Stream rates are in simulated time, so faster than real time a 50 Hz stream would go out at
50 Hz times the speedup. The guard lets each stream out at most ``WALL_CAP_HZ`` (or its own
rate, if higher) per wall second, with 25 % headroom for jitter at 1x.

It is a bucket rather than a minimum gap between sends because at 1x the loop catches up
after a stall (a busy machine, a paused process): the ticks it missed run back to back, and
each is due its telemetry. A minimum gap would drop every sample of that burst but one, and a
ground station computing from telemetry (``quad-sitl demo``'s rise times) would see a hole of
the stall's length. The bucket holds up to ``BURST_S`` of sends, so a stall up to that long
loses nothing. It starts with one send and fills only while the stream goes out slower than
its cap, which is to say at 1x: faster than real time it stays empty, and the stream goes out
at its cap with no burst, at any speedup.
"""

from __future__ import annotations

from dataclasses import dataclass

WALL_CAP_HZ = 50.0  # Hz: the least cap on any stream, per wall second
HEADROOM = 1.25  # the cap over the stream's own rate, for jitter at 1x
BURST_S = 1.0  # s of sends the bucket holds: the longest stall at 1x that loses no sample


@dataclass
class WallCap:
    """One stream's budget on one link.

    ``tokens`` is how many sends it may make now; ``wall`` [s] is when it was last refilled.
    """

    tokens: float
    wall: float

    @classmethod
    def start(cls, wall: float) -> WallCap:
        """A new stream's bucket at wall time ``wall`` [s], holding one send."""
        return cls(1.0, wall)

    def take(self, wall: float, interval_s: float) -> bool:
        """Spend one send at wall time ``wall`` [s] for a stream due every ``interval_s``
        simulated seconds; False (and nothing spent) when the stream is over its cap."""
        cap = _cap_hz(interval_s)
        self.tokens = min(_depth(cap), self.tokens + max(wall - self.wall, 0.0) * cap)
        self.wall = wall
        if self.tokens < 1.0:
            return False
        self.tokens -= 1.0
        return True


def _cap_hz(interval_s: float) -> float:
    return HEADROOM * max(WALL_CAP_HZ, 1.0 / interval_s)


def _depth(cap_hz: float) -> float:
    return max(1.0, cap_hz * BURST_S)
