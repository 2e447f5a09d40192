"""``quad-sitl run``: start the MAVLink vehicle and fly it in real time.

Parameters load in this order, each overriding the last: defaults, the saved parameter file
(``--state-dir``, default the working directory), ``--params FILE``, ``--set``. The saved file
then always holds the vehicle's values that differ from the defaults.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
from pathlib import Path

from quad_sitl.autopilot.flight import FlightController
from quad_sitl.autopilot.mission import MissionFiles, parse_wpl
from quad_sitl.autopilot.params import ParameterSet, listed, parse_assignments, read_param_file
from quad_sitl.mavlink_io import frames
from quad_sitl.mavlink_io.links import Endpoint, UdpLink, parse_endpoint
from quad_sitl.mavlink_io.params_proto import ParamStore
from quad_sitl.mavlink_io.server import Server
from quad_sitl.mavlink_io.signing import Signing, read_key_file
from quad_sitl.mavlink_io.tlog import TlogWriter
from quad_sitl.mavlink_io.vehicle import AUTOPILOTS, STATUSTEXT_MAX, MavlinkVehicle
from quad_sitl.sitl.compiled import BACKEND_HELP, SIM_BACKENDS, default_backend
from quad_sitl.sitl.errors import InputError

IDENTITY = {"ardupilot": "ArduCopter", "px4": "PX4"}
GCS_PORT = 14550
SDK_PORT = 14540


# Vehicle i of a fleet is system id 1+i, and 255 is the ground station's: one ground station
# tells 254 vehicles apart on one port.
MAX_COUNT = 254


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--instance",
        type=int,
        default=0,
        metavar="N",
        help="vehicle N of several: system id 1+N, SDK link 14540+N (as PX4)",
    )
    p.add_argument("--sysid", type=int, metavar="ID", help="system id (default 1+instance)")
    p.add_argument(
        "--autopilot",
        choices=AUTOPILOTS,
        default="ardupilot",
        help="the identity the vehicle speaks: ArduCopter's (default) or PX4's, with PX4's "
        "modes, parameters and missions (docs/px4.md)",
    )
    p.add_argument(
        "--count",
        type=int,
        metavar="N",
        help="N vehicles in this one process: vehicle i has system id 1+i and sends to "
        "--gcs-port and to --sdk-port + i",
    )
    p.add_argument(
        "--spacing",
        type=float,
        default=5.0,
        metavar="M",
        help="with --count: metres between the vehicles' homes (default 5)",
    )
    p.add_argument(
        "--grid",
        action="store_true",
        help="with --count: homes on a square grid instead of a line east",
    )
    p.add_argument(
        "--each",
        action="append",
        default=[],
        metavar="I:NAME=VALUE",
        help="with --count: set a parameter of vehicle I alone (repeatable)",
    )
    p.add_argument(
        "--gcs-port",
        type=int,
        default=GCS_PORT,
        metavar="PORT",
        help=f"the ground-station port on 127.0.0.1 (default {GCS_PORT})",
    )
    p.add_argument(
        "--sdk-port",
        type=int,
        default=SDK_PORT,
        metavar="PORT",
        help=f"the first SDK port on 127.0.0.1, + instance (default {SDK_PORT})",
    )
    p.add_argument(
        "--out",
        action="append",
        default=[],
        metavar="udp:HOST:PORT",
        help="send to this address and answer whoever replies (repeatable); "
        "replaces the defaults 127.0.0.1:14550 and 127.0.0.1:14540+N",
    )
    p.add_argument(
        "--listen",
        action="append",
        default=[],
        metavar="udp:HOST:PORT",
        help="also serve clients that connect to this address (repeatable)",
    )
    p.add_argument(
        "--allow-remote",
        action="store_true",
        help="allow non-loopback addresses in --out and --listen",
    )
    p.add_argument(
        "--home",
        default=None,
        metavar="LAT,LON,ALT",
        help="home position, degrees and metres AMSL (default ArduPilot's CMAC)",
    )
    p.add_argument(
        "--state-dir",
        default=".",
        metavar="DIR",
        help="where the parameter file is kept (default: working directory)",
    )
    p.add_argument("--log", metavar="DIR", help="record the session as a .tlog in DIR")
    p.add_argument(
        "--signing-key",
        metavar="FILE",
        help="MAVLink 2 signing: FILE holds a passphrase, the key is its SHA-256 "
        "(as MAVProxy's 'signing key PASSPHRASE')",
    )
    p.add_argument("--duration", type=float, metavar="S", help="stop after S simulated seconds")
    p.add_argument(
        "--speedup",
        default="1",
        metavar="N|max",
        help="simulated seconds per wall second (default 1); 'max' runs as fast as "
        "possible. Timers a peer sees are simulated time at every speedup",
    )
    p.add_argument(
        "--mission",
        metavar="FILE",
        help="fly this QGC WPL 110 mission (MAVProxy's 'wp save' format); it replaces the "
        "stored mission and is stored in --state-dir",
    )
    p.add_argument("--quiet", action="store_true", help="no status line")
    p.add_argument(
        "--view",
        action="store_true",
        help="also start 'quad-sitl view' (the live view in the browser) and send to it",
    )
    p.add_argument("--backend", choices=SIM_BACKENDS, default=None, help=BACKEND_HELP)


def build(args: argparse.Namespace):
    """The vehicle, its server, and what to print; raises InputError for user mistakes."""
    if getattr(args, "count", None) is not None:
        raise InputError("build() makes one vehicle: --count is build_fleet()'s")
    if args.instance < 0 or args.instance > 200:
        raise InputError(f"--instance must be in 0..200, got {args.instance}")
    sysid = args.sysid if args.sysid is not None else 1 + args.instance
    if not 1 <= sysid <= 255:
        raise InputError(f"--sysid must be in 1..255, got {sysid}")
    home = frames.parse_home(args.home) if args.home else frames.Home()
    outs = [parse_endpoint(o, "out", args.allow_remote) for o in args.out] or [
        Endpoint("out", "127.0.0.1", args.gcs_port),
        Endpoint("out", "127.0.0.1", args.sdk_port + args.instance),
    ]
    listens = [parse_endpoint(x, "listen", args.allow_remote) for x in args.listen]
    if getattr(args, "view", False):
        from quad_sitl.tools.view import VIEW_PORT

        outs.append(Endpoint("out", "127.0.0.1", VIEW_PORT))
    state_dir = _state_dir(args)
    mission_items = _mission(args)
    vehicle, links, recorder, store, warnings = _vehicle(
        args, sysid, home, outs + listens, state_dir, parse_assignments(args.set)
    )
    if mission_items is not None:
        vehicle.missions.replace_mission(mission_items)
    server = Server(vehicle, links, parse_speedup(args.speedup))
    warning = "; ".join(warnings) if warnings else None
    for text in warnings:
        vehicle.statustext(text[:STATUSTEXT_MAX], "warning")
    return server, vehicle, outs, listens, warning, recorder, store


def build_fleet(args: argparse.Namespace):
    """``--count N`` vehicles in one ``Fleet``: vehicle i has system id 1+i, sends to the
    ground-station port and to SDK port ``--sdk-port`` + i, and has its home ``--spacing`` m
    from the last, east along a line or on a grid (``--grid``). Returns the fleet and, per
    vehicle, (vehicle, outs, recorder); raises InputError for user mistakes."""
    from quad_sitl.mavlink_io.fleet import Fleet

    n = args.count
    if not 1 <= n <= MAX_COUNT:
        raise InputError(f"--count must be in 1..{MAX_COUNT}, got {n}")
    for flag, given in (("--out", args.out), ("--listen", args.listen), ("--sysid", args.sysid),
                        ("--instance", args.instance), ("--mission", args.mission),
                        ("--view", args.view)):  # fmt: skip
        if given:
            raise InputError(f"{flag} is for one vehicle; with --count each vehicle i sends to "
                             "--gcs-port and --sdk-port + i")  # fmt: skip
    if not 0.0 <= args.spacing <= 10_000.0:
        raise InputError(f"--spacing must be in 0..10000 m, got {args.spacing:g}")
    if args.sdk_port + n - 1 > 65535:
        raise InputError(f"--sdk-port {args.sdk_port} + {n} vehicles passes port 65535")
    per_vehicle = _each(args.each, n)
    base = frames.parse_home(args.home) if args.home else frames.Home()
    state_dir = _state_dir(args)
    common = parse_assignments(args.set)
    members, shown = [], []
    columns = math.ceil(math.sqrt(n)) if args.grid else n
    try:
        for i in range(n):
            north = -(i // columns) * args.spacing  # rows go south, columns east
            east = (i % columns) * args.spacing
            home = frames.offset_home(base, north, east)
            outs = [Endpoint("out", "127.0.0.1", args.gcs_port),
                    Endpoint("out", "127.0.0.1", args.sdk_port + i)]  # fmt: skip
            values = {**common, **per_vehicle.get(i, {})}
            vehicle, links, recorder, _, warnings = _vehicle(
                args, 1 + i, home, outs, state_dir, values
            )
            for text in warnings:
                vehicle.statustext(text[:STATUSTEXT_MAX], "warning")
                print(f"quad-sitl: warning: sysid {1 + i}: {text}", file=sys.stderr, flush=True)
            members.append((vehicle, links))
            shown.append((vehicle, outs, recorder))
    except BaseException:
        for _, links in members:  # a later vehicle failed: close what the others opened
            for link in links:
                link.close()
        raise
    return Fleet(members, parse_speedup(args.speedup)), shown


def _names_only(values: dict, persona: str) -> None:
    """Only the names the identity lists: under --autopilot px4 the flight code's
    ArduCopter-named parameters are PX4's to set (``params_px4.derive``), so one given
    directly would be overwritten; and ArduCopter's identity does not read PX4's."""
    shown = set(listed(persona))
    foreign = sorted(name for name in values if name not in shown)
    if foreign:
        other = "ArduCopter's" if persona == "px4" else "PX4's"
        raise InputError(f"{', '.join(foreign)}: {other} name(s), not the {IDENTITY[persona]} "
                         f"identity's (quad-sitl params --defaults --autopilot {persona} lists "
                         "them)")  # fmt: skip


def _each(items: list[str], n: int) -> dict[int, dict[str, float | int]]:
    """``--each I:NAME=VALUE`` as {vehicle index: {name: value}}."""
    out: dict[int, dict[str, float | int]] = {}
    for item in items:
        index, sep, assignment = item.partition(":")
        if not sep or not index.strip().isdigit():
            raise InputError(f"--each {item!r}: expected I:NAME=VALUE, I the vehicle's index")
        i = int(index)
        if not 0 <= i < n:
            raise InputError(f"--each {item!r}: vehicle index {i} is not in 0..{n - 1}")
        out.setdefault(i, {}).update(parse_assignments([assignment]))
    return out


def _state_dir(args: argparse.Namespace) -> Path:
    state_dir = Path(args.state_dir)
    if not state_dir.is_dir():
        raise InputError(f"--state-dir {state_dir} is not a directory")
    return state_dir


def _mission(args: argparse.Namespace):
    if not args.mission:
        return None
    path = Path(args.mission)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"--mission {path}: cannot be read: {exc}") from None
    return parse_wpl(text, str(path))  # InputError names the line


def _vehicle(args, sysid: int, home, endpoints: list[Endpoint], state_dir: Path, values: dict):
    """One MAVLink vehicle: parameters (defaults, its saved file, --params, then ``values``),
    flight controller, signing, links to ``endpoints``, log. Returns (vehicle, links,
    recorder, store, warnings)."""
    from quad_sitl.sitl.airframe import Airframe, load_airframe

    persona = getattr(args, "autopilot", "ardupilot")
    # Each identity keeps its own file: PX4's parameters drive ArduCopter-named ones.
    prefix = "quad-sitl-px4" if persona == "px4" else "quad-sitl"
    store = ParamStore(state_dir / f"{prefix}-sys{sysid}.parm")
    saved, warning = store.load()
    warnings = [warning] if warning else []
    params = ParameterSet(saved)
    given = dict(values)
    if args.params:
        notes: list[str] = []
        from_file = read_param_file(args.params, notes)
        params.update(from_file)
        given = {**from_file, **given}
        warnings += notes
    params.update(values)
    _names_only(given, persona)
    airframe = load_airframe(args.airframe) if args.airframe else Airframe()
    # The default backend falls back to the readable path where numba is installed but does not
    # import (a numpy it was not built for): a user who asked for nothing gets a vehicle.
    fc = FlightController(params, airframe, backend=args.backend or default_backend(),
                          fallback=args.backend is None)  # fmt: skip
    listed_names = set(listed(persona))
    changed = {k: v for k, v in params.changed().items() if k in listed_names}
    if changed != saved:
        store.save(changed)
    signing = None
    if args.signing_key:
        signing = Signing(
            read_key_file(args.signing_key), state_dir / f"quad-sitl-sys{sysid}.signing-clock"
        )
    links: list[UdpLink] = []
    try:
        for e in endpoints:
            links.append(UdpLink(e, sysid, 1))
        recorder = TlogWriter(Path(args.log), sysid, lambda: fc.t) if args.log else None
    except OSError as exc:
        for link in links:  # a later link or the log failed: close what was opened
            link.close()
        raise InputError(f"cannot open {e if len(links) < len(endpoints) else 'the log'}: "
                         f"{exc}") from None  # fmt: skip
    files = MissionFiles(state_dir, sysid)
    vehicle = MavlinkVehicle(fc, sysid, home, store, recorder, signing=signing,
                             mission_files=files, autopilot=persona)  # fmt: skip
    return vehicle, links, recorder, store, warnings + vehicle.load_warnings


def _run_fleet(args: argparse.Namespace) -> int:
    fleet, shown = build_fleet(args)
    first, last = shown[0][0].system_id, shown[-1][0].system_id
    print(
        f"quad-sitl: {len(shown)} vehicles, sysid {first}..{last} "
        f"({IDENTITY[args.autopilot]} identity, MAVLink 2), all sending to "
        f"udp:127.0.0.1:{args.gcs_port}; vehicle i also to "
        f"udp:127.0.0.1:{args.sdk_port}+i (udp:127.0.0.1:{args.sdk_port}.."
        f"{args.sdk_port + len(shown) - 1})",
        flush=True,
    )

    def stop(signum, frame):
        fleet.running = False

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)

    def report(f, stats: dict) -> None:
        if not args.quiet:
            print(fleet_status_line(f, stats), flush=True)
        for v in f.vehicles:
            v.flush_log()

    try:
        fleet.run(args.duration, report)
    finally:
        for v, _, recorder in shown:
            if v.signing is not None:
                v.signing.save()
            if recorder is not None:
                recorder.close()
        for link in fleet.links:
            link.close()
    return 0


def fleet_status_line(fleet, stats: dict) -> str:
    ms = fleet.members
    armed = sum(1 for m in ms if m.failed is None and m.vehicle.fc.armed)
    flying = sum(1 for m in ms if m.failed is None and m.vehicle.fc.flying)
    stopped = [str(m.vehicle.system_id) for m in ms if m.failed is not None]
    clients = sum(link.live_peers() for link in fleet.links)
    return (
        f"t={(fleet.world_tick * fleet.dt):8.1f}s {len(ms)} vehicles: {armed} armed, "
        f"{flying} flying"
        + (f", STOPPED sysid {','.join(stopped)}" if stopped else "")
        + f"  clients {clients}  tick {stats['period_mean_ms']:.3f}/{stats['period_p99_ms']:.2f}/"
        f"{stats['period_max_ms']:.1f} ms mean/p99/max, {stats['overruns']} overruns, "
        f"x{stats['speedup']:.1f}, clock {stats['clock_err_ms']:+.2f} ms, "
        f"{stats['load_pct']:.0f}% cpu"
    )


def _start_view(args: argparse.Namespace):
    """``quad-sitl view`` beside the vehicle, in its own process so that the page's work never
    takes the vehicle's core; it prints its URL."""
    import subprocess

    from quad_sitl.tools.child import cli_command
    from quad_sitl.tools.view import VIEW_PORT

    extra = ["--signing-key", args.signing_key] if args.signing_key else []
    return subprocess.Popen(cli_command("view", "--master", f"udpin:127.0.0.1:{VIEW_PORT}", *extra))


def parse_speedup(text: str) -> float:
    if text.strip().lower() == "max":
        return math.inf
    try:
        value = float(text)
    except ValueError:
        raise InputError(f"--speedup expects a number or 'max', got {text!r}") from None
    if not (math.isfinite(value) and 0 < value <= 1e6):
        raise InputError(f"--speedup must be in (0, 1e6] or 'max', got {text!r}")
    return value


def connect_help(
    outs: list[Endpoint],
    listens: list[Endpoint],
    sysid: int,
    signed: bool = False,
    autopilot: str = "ardupilot",
) -> str:
    lines = [
        f"quad-sitl: vehicle sysid {sysid} ({IDENTITY[autopilot]} identity, MAVLink 2) is running."
    ]
    if signed:
        lines.append(
            "  signing is on: commands, setpoints and PARAM_SET must be signed "
            "(MAVProxy: 'signing key PASSPHRASE')"
        )
    for e in outs:
        lines.append(f"  sending to {e}: connect with")
        lines.append(f"    mavproxy.py --master=udpin:{e.host}:{e.port}")
        lines.append(
            f'    python -c "from pymavlink import mavutil; m = mavutil.mavlink_connection('
            f"'udpin:{e.host}:{e.port}'); print(m.wait_heartbeat())\""
        )
    for e in listens:
        lines.append(f"  listening on {e}: connect with")
        lines.append(f"    mavproxy.py --master=udpout:{e.host}:{e.port}")
        lines.append(
            f'    python -c "from pymavlink import mavutil; m = mavutil.mavlink_connection('
            f"'udpout:{e.host}:{e.port}'); m.mav.ping_send(0, 0, 0, 0); "
            f'print(m.wait_heartbeat())"'
        )
    return "\n".join(lines)


def status_line(vehicle: MavlinkVehicle, stats: dict, links: list) -> str:
    fc = vehicle.fc
    x = fc.state
    n, e, d = frames.ned_from_nwu(x[0], x[1], x[2])
    r, p, y = frames.euler_ned_from_paper(x[3], x[4], x[5])
    clients = sum(link.live_peers() for link in links)
    send_errors = sum(getattr(link, "send_errors", 0) for link in links)
    last = next((link.last_send_error for link in links if getattr(link, "last_send_error", "")),
                "")  # fmt: skip
    c = vehicle.counters
    refused = (c["rejected_setpoints"] + c["refused_commands"] + vehicle.params.refused
               + (sum(v for k, v in vehicle.signing.counters.items() if k != "accepted")
                  if vehicle.signing else 0))  # fmt: skip
    return (
        f"t={fc.t:8.1f}s {fc.mode.name:<9} {'ARMED' if fc.armed else 'disarmed':<8} "
        f"N{n:+7.2f} E{e:+7.2f} D{d:+7.2f} m  roll{math.degrees(r):+6.1f} "
        f"pitch{math.degrees(p):+6.1f} yaw{math.degrees(y):+7.1f} deg  clients {clients}  "
        f"refused {refused}, ignored {c['ignored_target']}, bad frames {c['bad_frames']}"
        + (f", send errors {send_errors} ({last})" if send_errors else "")
        + (f", LOG ERRORS {c['log_errors']}" if c["log_errors"] else "")
        + "  "
        f"tick {stats['period_mean_ms']:.3f}/{stats['period_p99_ms']:.2f}/"
        f"{stats['period_max_ms']:.1f} ms mean/p99/max, {stats['overruns']} overruns, "
        f"x{stats['speedup']:.1f}, clock {stats['clock_err_ms']:+.2f} ms, "
        f"{stats['load_pct']:.0f}% cpu"
    )


def cmd_run(args: argparse.Namespace) -> int:
    if args.count is not None:
        return _run_fleet(args)
    server, vehicle, outs, listens, warning, recorder, _ = build(args)
    print(
        connect_help(outs, listens, vehicle.system_id, vehicle.signing is not None, args.autopilot),
        flush=True,
    )
    if warning:
        print(f"quad-sitl: warning: {warning}", file=sys.stderr, flush=True)

    def stop(signum, frame):
        server.running = False

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)

    def report(v: MavlinkVehicle, stats: dict) -> None:
        if not args.quiet:
            print(status_line(v, stats, server.links), flush=True)
        v.flush_log()

    view = _start_view(args) if args.view else None
    try:
        server.run(args.duration, report)
    finally:
        if view is not None:
            view.terminate()
            view.wait(10)
        if vehicle.signing is not None:
            vehicle.signing.save()
        for link in server.links:
            link.close()
        if recorder is not None:
            recorder.close()
            print(f"quad-sitl: log written to {recorder.path}", flush=True)
    return 0
