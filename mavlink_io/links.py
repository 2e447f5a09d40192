"""UDP links: where the vehicle sends, whom it answers, and how datagrams become messages.

An *out* link sends to a fixed address (a ground station waiting with ``udpin``) and answers
whoever writes back to its socket. A *listen* link binds an address and serves the clients that
write to it (``udpout``). Each link has its own MAVLink encoder, so sequence numbers are per
link, and one parser per peer, so a broken datagram from one client cannot garble another's.
"""

from __future__ import annotations

import errno
import ipaddress
import random
import socket
import time
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink
from quad_sitl.sitl.errors import InputError

MAX_DATAGRAMS_PER_POLL = 200  # bounds the receive work of one loop iteration
PEER_TIMEOUT_S = 5.0  # wall seconds without traffic before a peer no longer counts as live
# Wall seconds without traffic before a peer stops getting telemetry and loses its slot:
# ground stations heartbeat at 1 Hz, so 30 s of silence is a client that went away.
FORGET_S = 30.0
MAX_PEERS = 32


@dataclass(frozen=True)
class Endpoint:
    kind: str  # "out" or "listen"
    host: str
    port: int

    def __str__(self) -> str:
        return f"udp:{self.host}:{self.port}"


def free_udp_port() -> int:
    """A UDP port on loopback that nothing is bound to right now (for tests and tools)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def free_udp_block(n: int) -> int:
    """The first of ``n`` consecutive UDP ports on loopback that are free right now (the SDK
    ports of ``run --count n``, in tests and the bench)."""
    rng = random.Random()
    for _ in range(200):
        base = rng.randrange(20000, 60000 - n)
        socks = []
        try:
            for port in range(base, base + n):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind(("127.0.0.1", port))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise OSError(f"no {n} consecutive free UDP ports on loopback")


def parse_endpoint(text: str, kind: str, allow_remote: bool = False) -> Endpoint:
    """``udp:HOST:PORT`` (or ``HOST:PORT``). Non-loopback hosts need ``allow_remote``."""
    body = text[4:] if text.startswith("udp:") else text
    host, sep, port_text = body.rpartition(":")
    if not sep or not host:
        raise InputError(f"expected udp:HOST:PORT, got {text!r}")
    try:
        port = int(port_text)
    except ValueError:
        raise InputError(f"{text!r}: port {port_text!r} is not a number") from None
    if not 0 < port < 65536:
        raise InputError(f"{text!r}: port must be in 1..65535")
    try:
        addr = ipaddress.ip_address(socket.gethostbyname(host))
    except (OSError, ValueError):
        raise InputError(f"{text!r}: cannot resolve host {host!r}") from None
    if not addr.is_loopback and not allow_remote:
        raise InputError(f"{text!r} is not a loopback address; pass --allow-remote to open it")
    return Endpoint(kind, str(addr), port)


def end_datagram(parser: mavlink.MAVLink) -> None:
    """Drop a partial frame left at the end of a datagram: UDP never splits frames, so those
    bytes can only be garbage, and kept they would swallow the start of the next datagram."""
    if parser.buf_len() > 0:
        parser.buf = bytearray()
        parser.buf_index = 0
        parser.expected_length = mavlink.HEADER_LEN_V1 + 2
        parser.have_prefix_error = False


def new_parser() -> mavlink.MAVLink:
    """A parser as each peer has one: robust, MAVLink 1 and 2."""
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    return parser


def parse_datagram(parser: mavlink.MAVLink, data: bytes) -> tuple[list, mavlink.MAVLink]:
    """The messages of one datagram, and the parser for the next (a new one if this datagram
    broke it: a hostile datagram must not take the vehicle down)."""
    try:
        msgs = parser.parse_buffer(data) or []
        end_datagram(parser)
        return msgs, parser
    except Exception:
        return [], new_parser()


@dataclass
class Peer:
    parser: mavlink.MAVLink
    last_seen: float = field(default_factory=time.monotonic)


class UdpLink:
    """One socket, its peers, its encoder."""

    def __init__(self, endpoint: Endpoint, system_id: int, component_id: int) -> None:
        self.endpoint = endpoint
        self.mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        if endpoint.kind == "listen":
            # No SO_REUSEADDR: on UDP it would let a second vehicle bind the same port and
            # take its traffic; a clash must fail loudly instead.
            self.sock.bind((endpoint.host, endpoint.port))
            self.target = None
        else:
            bind_host = "127.0.0.1" if ipaddress.ip_address(endpoint.host).is_loopback else ""
            self.sock.bind((bind_host, 0))
            self.target = (endpoint.host, endpoint.port)
        self.peers: dict[tuple[str, int], Peer] = {}
        self.sent = 0
        self.received = 0
        self.send_errors = 0
        self.last_send_error = ""
        self._next_sweep = 0.0  # monotonic s: when stale peers are next looked for
        self.drained = True  # the last receive read the socket empty

    def fileno(self) -> int:
        return self.sock.fileno()

    def addresses(self, now: float | None = None) -> list[tuple[str, int]]:
        """Where telemetry goes: the fixed target (an out link), and every peer heard from
        in the last FORGET_S wall seconds. A client that went away stops getting the
        stream, and its slot is freed."""
        now = time.monotonic() if now is None else now
        self._forget_stale(now)
        out = list(self.peers)
        if self.target is not None and self.target not in self.peers:
            out.append(self.target)
        return out

    def send(self, data: bytes) -> None:
        for addr in self.addresses():
            try:
                self.sock.sendto(data, addr)
                self.sent += 1
            except OSError as exc:
                # Nobody listening yet, a full buffer, a route gone: UDP drops, and the vehicle
                # keeps flying. Counted, and the last reason kept for the status line.
                self.send_errors += 1
                self.last_send_error = errno.errorcode.get(exc.errno, str(exc))

    def receive(
        self, max_datagrams: int = MAX_DATAGRAMS_PER_POLL
    ) -> list[tuple[tuple[str, int], object]]:
        """Every message waiting (at most ``max_datagrams`` datagrams), with its sender;
        ``drained`` says afterwards whether the socket was read empty."""
        out = []
        self.drained = False
        for _ in range(max_datagrams):
            try:
                data, addr = self.sock.recvfrom(4096)
            except BlockingIOError:
                self.drained = True
                break
            except OSError:  # ICMP port unreachable from an earlier send, on Linux
                continue
            peer = self.peers.get(addr)
            if peer is None:
                if len(self.peers) >= MAX_PEERS:
                    self._forget_stale(time.monotonic(), force=True)
                    if len(self.peers) >= MAX_PEERS:
                        continue
                peer = self.peers[addr] = Peer(new_parser())
            peer.last_seen = time.monotonic()
            self.received += 1
            msgs, peer.parser = parse_datagram(peer.parser, data)
            out.extend((addr, m) for m in msgs)
        return out

    def discard(self, max_datagrams: int = MAX_DATAGRAMS_PER_POLL) -> int:
        """Read and drop up to ``max_datagrams`` datagrams unparsed (a stopped vehicle's)."""
        for n in range(max_datagrams):
            try:
                self.sock.recvfrom(4096)
            except BlockingIOError:
                return n
            except OSError:
                continue
        return max_datagrams

    def live_peers(self, now: float | None = None) -> int:
        now = time.monotonic() if now is None else now
        return sum(1 for p in self.peers.values() if now - p.last_seen < PEER_TIMEOUT_S)

    def _forget_stale(self, now: float, force: bool = False) -> None:
        """Drop peers silent for FORGET_S, or for PEER_TIMEOUT_S when ``force``d by a full
        table (looked for at most once a second otherwise)."""
        if not force and now < self._next_sweep:
            return
        self._next_sweep = now + 1.0
        limit = PEER_TIMEOUT_S if force else FORGET_S
        for addr in [a for a, p in self.peers.items() if now - p.last_seen > limit]:
            del self.peers[addr]

    def close(self) -> None:
        self.sock.close()
