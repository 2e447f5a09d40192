"""Coverage-guided fuzzing of the vehicle's whole receive path, with atheris.

``quad-sitl selftest --fuzz SECONDS``. One input is a short session with a vehicle that has no
socket (``mavlink_io.memory.MemoryLink``): datagrams exactly as ``UdpLink`` parses them
(``links.parse_datagram``), then ``MavlinkVehicle.handle`` (target checks, signing, every
handler: commands, setpoints, parameters, missions, fences, rally points), with simulated
time passing between them so that timeouts, mission uploads and modes run. After each input
the controllers' references and the plant's state must be finite: a non-finite value that
reached them is a finding, as is any exception (``raise_errors``: a handler's exception,
which the vehicle would otherwise count and survive, is a crash here).

The input's format (``encode`` writes it; the seed corpus is real traffic in it):

- byte 0: the vehicle. Bit 1 set: the PX4 identity's (``--autopilot px4``), without
  signing; else even: ArduCopter's without signing; odd: one that signs and requires it.
- then records. ``0..239``: a datagram of that many bytes follows. ``240..247``: advance
  ``(b - 239) * 5`` physics ticks, ``MAX_TICKS`` in all at most. ``248``: the next
  datagram's messages are signed with the signing vehicle's key at the current time before
  delivery (as a signed client would), so that signed orders reach the handlers; unsigned
  and badly signed ones test the checks.

The three vehicles are kept between inputs, so that time and state build up as in a flight,
and are made anew every ``RESET_EVERY`` inputs; ``replay`` runs inputs on fresh ones, so that a
finding can be reproduced alone and kept as a regression test (``tests/test_fuzz.py``).
"""

from __future__ import annotations

import importlib
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

DATAGRAM_MAX = 239  # record bytes 0..239: a datagram of that length
ADVANCE0 = 240  # 240..247: advance ticks
SIGN_NEXT = 248
TICKS_PER_STEP = 5
MAX_TICKS = 20  # physics ticks one input may advance (time also passes across inputs)
RESET_EVERY = 2000  # inputs between two fresh vehicles
KEY = bytes(range(32))  # the signing vehicle's key (a fuzzer's, not a secret)
INSTRUMENTED = tuple(
    f"quad_sitl.mavlink_io.{m}"
    for m in ("links", "signing", "frames", "identity", "rc_input", "params_proto", "mission",
              "setpoints", "commands", "vehicle", "identity_px4", "px4", "mission_px4",
              "params_px4_proto")
)  # fmt: skip
CORPUS = Path(__file__).with_name("fuzz_corpus")  # the seeds, installed with the package


class NonFiniteError(AssertionError):
    """A non-finite value reached the controllers or the plant."""


@dataclass
class Stats:
    inputs: int = 0  # inputs run: the vehicles are made anew every ``reset_every``
    messages: int = 0  # messages handed to a vehicle


class Target:
    """The fuzz target: ``one_input(data)`` runs one session (the module docstring)."""

    def __init__(self, reset_every: int = RESET_EVERY) -> None:
        self.reset_every = reset_every
        self.stats = Stats()
        self._checked: dict[int, int] = {}
        self._fresh()

    def _fresh(self) -> None:
        from pymavlink.dialects.v20 import ardupilotmega as mavlink
        from quad_sitl.mavlink_io.signing import Signing, sign_encoder

        self.plain = _vehicle(None)
        self.signed = _vehicle(Signing(KEY))
        self.px4 = _vehicle(None, "px4")
        self.signer = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        sign_encoder(self.signer, KEY, 1)

    def one_input(self, data: bytes) -> None:
        from quad_sitl.mavlink_io.links import new_parser, parse_datagram
        from quad_sitl.mavlink_io.signing import now_10us

        st = self.stats
        st.inputs += 1
        if st.inputs % self.reset_every == 0:
            self._fresh()
        if not data:
            return
        if data[0] & 2:
            vehicle, link = self.px4
        else:
            vehicle, link = self.signed if data[0] & 1 else self.plain
        parser = new_parser()
        i, n, sign, ticks_left = 1, len(data), False, MAX_TICKS
        while i < n:
            b = data[i]
            i += 1
            if b <= DATAGRAM_MAX:
                chunk = data[i : i + b]
                i += b
                msgs, parser = parse_datagram(parser, chunk)
                if sign:
                    sign = False
                    self.signer.signing.timestamp = max(self.signer.signing.timestamp,
                                                        now_10us())  # fmt: skip
                    msgs = _resigned(self.signer, msgs)
                for msg in msgs:
                    st.messages += 1
                    vehicle.handle(link, ("memory", 0), msg)
            elif b < SIGN_NEXT:
                ticks = min((b - ADVANCE0 + 1) * TICKS_PER_STEP, ticks_left)
                ticks_left -= ticks
                while ticks > 0:
                    ticks -= vehicle.advance(ticks)
            elif b == SIGN_NEXT:
                sign = True
        check_finite(vehicle, self._checked)


def check_finite(vehicle, checked: dict | None = None) -> None:
    """Raise ``NonFiniteError`` if a reference of the controllers, the plant's state or a
    parameter is not finite. ``checked`` remembers the parameters' version last checked."""
    fc = vehicle.fc
    snap = fc.snapshot()
    values = {
        "state": snap.state,
        "position_target": snap.position_target,
        "velocity_target": snap.velocity_target,
        "command_position": snap.command_position,
        "attitude target": (snap.target_phi, snap.target_theta, snap.target_psi),
        "thrust target": (snap.target_thrust,),
    }
    for what, v in values.items():
        if not all(math.isfinite(x) for x in v):
            raise NonFiniteError(f"{what} is not finite: {v}")
    version = fc.params.version
    if checked is not None and checked.get(id(fc)) == version:
        return
    bad = [name for name, value in fc.params.items() if not math.isfinite(value)]
    if bad:
        raise NonFiniteError(f"parameters not finite: {bad}")
    if checked is not None:
        checked[id(fc)] = version


def _vehicle(signing, autopilot: str = "ardupilot"):
    """A vehicle on a memory link. Its plant steps compiled when numba is there (the ticks
    between datagrams are the fuzzer's time, not its target: in Python they were most of
    it)."""
    import importlib.util

    from quad_sitl.autopilot.flight import FlightController
    from quad_sitl.autopilot.params import ParameterSet
    from quad_sitl.mavlink_io.frames import Home
    from quad_sitl.mavlink_io.memory import MemoryLink
    from quad_sitl.mavlink_io.vehicle import MavlinkVehicle

    backend = "numba" if importlib.util.find_spec("numba") else "python"
    fc = FlightController(ParameterSet({}), backend=backend)
    fc.sim.warm_up()  # compiled (or loaded) now, not inside an input that libFuzzer times
    vehicle = MavlinkVehicle(fc, 1, Home(), None, wall_clock=lambda: fc.t, signing=signing,
                             autopilot=autopilot)  # fmt: skip
    vehicle.raise_errors = True  # a handler's exception is a finding, not a counted error
    link = MemoryLink(1, keep=False)
    vehicle.add_link(link)
    return vehicle, link


def _resigned(signer, msgs: list) -> list:
    """``msgs`` packed again by a signing client and parsed back: signed, as sent."""
    from quad_sitl.mavlink_io.links import new_parser, parse_datagram

    out = []
    for m in msgs:
        if m.get_type() == "BAD_DATA":
            continue
        signer.srcSystem, signer.srcComponent = m.get_srcSystem(), m.get_srcComponent()
        try:
            data = m.pack(signer, force_mavlink1=False)
        except Exception:  # a field pymavlink cannot pack again: left out, as a client would
            continue
        out += parse_datagram(new_parser(), data)[0]
    return out


# --- the seed corpus ----------------------------------------------------------------------


def seed_from_tlog(tlog: Path, out: Path, window: int = 5) -> int:
    """Seeds from real traffic: the messages clients sent to a vehicle, read from its tlog
    (``quad-sitl run --log``), ``window`` at a time, with the time between them, plain and
    signed; returns how many files it wrote to ``out``."""
    import hashlib

    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(tlog), dialect="ardupilotmega")
    sent = []
    while (m := log.recv_msg()) is not None:
        if m.get_srcSystem() != 1 and m.get_type() != "BAD_DATA":
            sent.append((m._timestamp, bytes(m.get_msgbuf())))
    out.mkdir(parents=True, exist_ok=True)
    n = 0
    for i in range(0, len(sent), window):
        win = sent[i : i + window]
        recs = [(b, min(int(1000 * ((win[j + 1][0] if j + 1 < len(win) else t) - t)), 20))
                for j, (t, b) in enumerate(win)]  # fmt: skip
        for signed in (False, True):
            data = encode([(b, k, signed) for b, k in recs], signed)
            name = f"tlog{'-signed' if signed else ''}-{hashlib.sha1(data).hexdigest()[:12]}"
            (out / name).write_bytes(data)
            n += 1
    return n


def qgc_seeds(out: Path) -> int:
    """Seeds of what QGroundControl sends after the vehicle's MISSION_REQUEST_INT: a mission,
    a fence and a rally upload, and a GUIDED session (mode, arm, takeoff, position, velocity
    and attitude setpoints), plain and signed; returns how many files it wrote."""
    import hashlib

    from pymavlink.dialects.v20 import ardupilotmega as m

    mk = m.MAVLink(None, srcSystem=255, srcComponent=190)
    lat, lon = int(-35.36326e7), int(149.16523e7)

    def item(seq, cmd, frame, x, y, z, kind=0, p1=0.0):
        return mk.mission_item_int_encode(1, 1, seq, frame, cmd, 0, 1, p1, 0, 0, 0, x, y, z,
                                          kind).pack(mk)  # fmt: skip

    box = [(500, 500), (500, -500), (-500, -500), (-500, 500)]
    sessions = {
        "qgc-mission": [mk.mission_count_encode(1, 1, 4, 0).pack(mk),
                        item(0, 16, 0, lat, lon, 584), item(1, 22, 3, 0, 0, 5),
                        item(2, 16, 3, lat + 200, lon, 5), item(3, 21, 3, 0, 0, 0)],
        "qgc-fence": [mk.mission_count_encode(1, 1, 4, 1).pack(mk)]
        + [item(s, 5001, 0, lat + dx, lon + dy, 0, 1, 4) for s, (dx, dy) in enumerate(box)],
        "qgc-rally": [mk.mission_count_encode(1, 1, 1, 2).pack(mk),
                      item(0, 5100, 3, lat + 100, lon, 10, 2)],
        "qgc-guided": [
            mk.command_long_encode(1, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0).pack(mk),
            mk.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(mk),
            mk.command_long_encode(1, 1, 22, 0, 0, 0, 0, 0, 0, 0, 3).pack(mk),
            mk.set_position_target_local_ned_encode(0, 1, 1, 1, 0b110111111000, 1, 0, -3,
                                                    0, 0, 0, 0, 0, 0, 0, 0).pack(mk),
            mk.set_position_target_local_ned_encode(0, 1, 1, 1, 0b110111000111, 0, 0, 0,
                                                    1, 0, 0, 0, 0, 0, 0, 0).pack(mk),
            mk.set_attitude_target_encode(0, 1, 1, 0b00000111, [1, 0, 0, 0], 0, 0, 0,
                                          0.5).pack(mk),
        ],
    }  # fmt: skip
    out.mkdir(parents=True, exist_ok=True)
    n = 0
    for name, frames in sessions.items():
        ticks = 20 if name == "qgc-guided" else 5
        for signed in (False, True) if name == "qgc-guided" else (False,):
            data = encode([(b, ticks, signed) for b in frames], signed)
            tag = f"{name}{'-signed' if signed else ''}-{hashlib.sha1(data).hexdigest()[:12]}"
            (out / tag).write_bytes(data)
            n += 1
    return n


def encode(datagrams: list[tuple[bytes, int, bool]], signed: bool = False) -> bytes:
    """An input of ``(datagram, ticks after it, sign it)`` records."""
    out = bytearray([1 if signed else 0])
    for data, ticks, sign in datagrams:
        while len(data) > DATAGRAM_MAX:  # cannot be one record: cut (a fuzzer's datagram)
            data = data[:DATAGRAM_MAX]
        if sign:
            out.append(SIGN_NEXT)
        out.append(len(data))
        out += data
        steps = round(ticks / TICKS_PER_STEP)
        while steps > 0:
            k = min(steps, SIGN_NEXT - ADVANCE0)
            out.append(ADVANCE0 + k - 1)
            steps -= k
    return bytes(out)


# --- running it ---------------------------------------------------------------------------


def replay(paths: list[Path]) -> list[tuple[Path, str]]:
    """Each input on fresh vehicles; returns the ones that fail and why."""
    failed = []
    for path in paths:
        target = Target(reset_every=1)
        try:
            target.one_input(path.read_bytes())
        except Exception as exc:
            failed.append((path, f"{type(exc).__name__}: {exc}"))
    return failed


def run_fuzz(seconds: float, corpus: Path = CORPUS, work: Path | None = None,
             jobs: int = 1) -> dict:  # fmt: skip
    """Fuzz for ``seconds`` in ``jobs`` child processes (libFuzzer owns the process it runs
    in), each growing its own copy of ``corpus`` under ``work``; returns the figures."""
    import re
    import shutil
    import subprocess
    import tempfile

    from quad_sitl.sitl.errors import InputError

    try:
        import atheris  # noqa: F401
    except ImportError:
        raise InputError("the fuzzer needs atheris: pip install 'quad-sitl[fuzz]'") from None
    if jobs < 1:
        raise InputError(f"--jobs must be 1 or more, got {jobs}")
    work = Path(tempfile.mkdtemp(prefix="quad-sitl-fuzz-")) if work is None else work
    seeds = [f for f in corpus.iterdir() if f.is_file()]
    procs = []
    t0 = time.monotonic()
    for j in range(jobs):
        d = work / f"job{j}"
        (d / "corpus").mkdir(parents=True, exist_ok=True)
        for f in seeds:
            shutil.copy(f, d / "corpus" / f.name)
        cmd = [sys.executable, "-P", "-m", "quad_sitl.tools.fuzz", str(d / "corpus"),
               f"-max_total_time={max(1, round(seconds))}", "-max_len=1024", "-timeout=30",
               "-rss_limit_mb=4096", f"-seed={j + 1}", f"-artifact_prefix={d}/",
               "-print_final_stats=1"]  # fmt: skip
        log = (d / "fuzz.log").open("w")
        procs.append((subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=d), d, log))
    runs, cov, exits = 0, [], []
    for proc, d, log in procs:
        exits.append(proc.wait())
        log.close()
        text = (d / "fuzz.log").read_text()
        done = re.findall(r"stat::number_of_executed_units:\s*(\d+)", text)
        runs += int(done[-1]) if done else int((re.findall(r"#(\d+)\s", text) or ["0"])[-1])
        cov += [int(c) for c in re.findall(r"cov: (\d+)", text)[-1:]]
    wall = time.monotonic() - t0
    crashes = sorted(str(p) for p in work.glob("job*/crash-*")) + sorted(
        str(p) for p in work.glob("job*/timeout-*")
    )
    grown = {f.name: f for f in work.glob("job*/corpus/*")}
    return {
        "seconds": wall,
        "jobs": jobs,
        "executions": runs,
        "rate": runs / wall if wall > 0 else 0.0,
        "edges": max(cov) if cov else None,
        "seeds": len(seeds),
        "corpus": sorted(grown.values()),
        "crashes": crashes,
        "exits": exits,
        "work": work,
    }


def report(seconds: float, corpus: Path | None = None, jobs: int = 1) -> int:
    """``quad-sitl selftest --fuzz``: fuzz, then replay the grown corpus under coverage.py
    for the line coverage of ``mavlink_io``; prints the figures. Exit status 1 on a crash."""
    r = run_fuzz(seconds, corpus or CORPUS, jobs=jobs)
    lines = line_coverage(r["corpus"])
    print(
        f"fuzz: {r['executions']} executions in {r['seconds']:.0f} s ({r['rate']:.0f}/s, "
        f"{r['jobs']} process{'es' if r['jobs'] > 1 else ''}); coverage {r['edges']} edges, "
        + (
            f"{lines:.1f} % of mavlink_io's lines"
            if lines is not None
            else "line coverage needs coverage.py"
        )
        + f"; corpus {r['seeds']} seeds -> {len(r['corpus'])} inputs; "
        f"crashes {len(r['crashes'])}"
    )
    for c in r["crashes"]:
        print(f"  crash: {c} (replay: python -m quad_sitl.tools.fuzz {c})")
    print(f"  logs and corpus: {r['work']}")
    return 1 if r["crashes"] or any(e not in (0,) for e in r["exits"]) else 0


def line_coverage(paths: list[Path]) -> float | None:
    """Percent of ``mavlink_io``'s lines that replaying ``paths`` on fresh vehicles runs, by
    coverage.py in a new process (so that module-level lines count), or None without it."""
    import importlib.util
    import subprocess
    import tempfile

    if importlib.util.find_spec("coverage") is None:
        return None
    with tempfile.NamedTemporaryFile("w", suffix=".txt", delete=False) as f:
        f.write("\n".join(str(p) for p in paths))
    try:
        cmd = [sys.executable, "-P", "-m", "quad_sitl.tools.fuzz", "--line-coverage", f.name]
        out = subprocess.run(cmd, capture_output=True, text=True)
    finally:
        os.unlink(f.name)
    try:
        return float(out.stdout.strip().splitlines()[-1])
    except (ValueError, IndexError):
        raise RuntimeError(f"line coverage failed: {out.stdout}{out.stderr}") from None


def _line_coverage_here(list_file: str) -> None:
    import coverage

    src = Path(__file__).resolve().parents[1] / "mavlink_io"
    cov = coverage.Coverage(source=[str(src)], data_file=None)
    cov.start()
    failed = replay([Path(x) for x in Path(list_file).read_text().split("\n") if x])
    cov.stop()
    with open(os.devnull, "w") as sink:
        percent = cov.report(file=sink, show_missing=False)
    for path, why in failed:
        print(f"failed: {path}: {why}")
    print(f"{percent:.2f}")


def main(argv: list[str]) -> None:
    """libFuzzer's command line: ``python -m quad_sitl.tools.fuzz CORPUS [-flags]``; given
    files instead of a folder, it runs each once (a crash's replay)."""
    import atheris

    # The receive path is instrumented for coverage; telemetry (the send path, run at every
    # tick) and the tlog are not: instrumented, they made an input ten times slower.
    with atheris.instrument_imports(include=list(INSTRUMENTED)):
        for name in INSTRUMENTED:
            importlib.import_module(name)
    target = Target()
    atheris.Setup([str(_launcher()), *argv], target.one_input)
    atheris.Fuzz()


def _launcher() -> Path:
    """An executable that starts this fuzzer: libFuzzer runs ``argv[0]`` again for
    ``-merge`` and ``-fork``, and ``python -m`` leaves a plain, non-executable .py there."""
    import shlex
    import tempfile

    path = Path(tempfile.gettempdir()) / f"quad-sitl-fuzz-{os.getuid()}"
    text = f'#!/bin/sh\nexec {shlex.quote(sys.executable)} -P -m quad_sitl.tools.fuzz "$@"\n'
    if not path.exists() or path.read_text() != text:
        tmp = path.with_name(f"{path.name}.{os.getpid()}")
        tmp.write_text(text)
        tmp.chmod(0o755)
        os.replace(tmp, path)
    return path


if __name__ == "__main__":
    if sys.argv[1:2] == ["--line-coverage"]:
        _line_coverage_here(sys.argv[2])
    else:
        main(sys.argv[1:])
