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
from quad_sitl.autopilot.params import ParameterSet, parse_assignments, read_param_file
from quad_sitl.mavlink_io import frames
from quad_sitl.mavlink_io.links import Endpoint, UdpLink, parse_endpoint
from quad_sitl.mavlink_io.params_proto import ParamStore
from quad_sitl.mavlink_io.server import Server
from quad_sitl.mavlink_io.signing import Signing, read_key_file
from quad_sitl.mavlink_io.tlog import TlogWriter
from quad_sitl.mavlink_io.vehicle import STATUSTEXT_MAX, MavlinkVehicle
from quad_sitl.sitl.errors import InputError

GCS_PORT = 14550
SDK_PORT = 14540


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
    p.add_argument("--backend", choices=["python", "numba"], default="python")


def build(args: argparse.Namespace):
    """The vehicle, its server, and what to print; raises InputError for user mistakes."""
    from quad_sitl.sitl.airframe import Airframe, load_airframe

    if args.instance < 0 or args.instance > 200:
        raise InputError(f"--instance must be in 0..200, got {args.instance}")
    sysid = args.sysid if args.sysid is not None else 1 + args.instance
    if not 1 <= sysid <= 255:
        raise InputError(f"--sysid must be in 1..255, got {sysid}")
    home = frames.parse_home(args.home) if args.home else frames.Home()
    outs = [parse_endpoint(o, "out", args.allow_remote) for o in args.out] or [
        Endpoint("out", "127.0.0.1", GCS_PORT),
        Endpoint("out", "127.0.0.1", SDK_PORT + args.instance),
    ]
    listens = [parse_endpoint(x, "listen", args.allow_remote) for x in args.listen]
    if getattr(args, "view", False):
        from quad_sitl.tools.view import VIEW_PORT

        outs.append(Endpoint("out", "127.0.0.1", VIEW_PORT))

    state_dir = Path(args.state_dir)
    if not state_dir.is_dir():
        raise InputError(f"--state-dir {state_dir} is not a directory")
    store = ParamStore(state_dir / f"quad-sitl-sys{sysid}.parm")
    saved, warning = store.load()
    warnings = [warning] if warning else []
    params = ParameterSet(saved)
    if args.params:
        notes: list[str] = []
        params.update(read_param_file(args.params, notes))
        warnings += notes
    mission_items = None
    if args.mission:
        path = Path(args.mission)
        try:
            text = path.read_text()
        except (OSError, UnicodeDecodeError) as exc:
            raise InputError(f"--mission {path}: cannot be read: {exc}") from None
        mission_items = parse_wpl(text, str(path))  # InputError names the line
    params.update(parse_assignments(args.set))
    airframe = load_airframe(args.airframe) if args.airframe else Airframe()
    fc = FlightController(params, airframe, backend=args.backend)
    if params.changed() != saved:
        store.save(params.changed())

    signing = None
    if args.signing_key:
        signing = Signing(
            read_key_file(args.signing_key), state_dir / f"quad-sitl-sys{sysid}.signing-clock"
        )
    links: list[UdpLink] = []
    try:
        for e in outs + listens:
            links.append(UdpLink(e, sysid, 1))
        recorder = TlogWriter(Path(args.log), sysid, lambda: fc.t) if args.log else None
    except OSError as exc:
        for link in links:  # a later link or the log failed: close what was opened
            link.close()
        raise InputError(f"cannot open {e if len(links) < len(outs + listens) else 'the log'}: "
                         f"{exc}") from None  # fmt: skip
    files = MissionFiles(state_dir, sysid)
    vehicle = MavlinkVehicle(fc, sysid, home, store, recorder, signing=signing,
                             mission_files=files)  # fmt: skip
    warnings += vehicle.load_warnings
    if mission_items is not None:
        vehicle.missions.replace_mission(mission_items)
    server = Server(vehicle, links, parse_speedup(args.speedup))
    warning = "; ".join(warnings) if warnings else None
    for text in warnings:
        vehicle.statustext(text[:STATUSTEXT_MAX], "warning")
    return server, vehicle, outs, listens, warning, recorder, store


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
    outs: list[Endpoint], listens: list[Endpoint], sysid: int, signed: bool = False
) -> str:
    lines = [f"quad-sitl: vehicle sysid {sysid} (ArduCopter identity, MAVLink 2) is running."]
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
    server, vehicle, outs, listens, warning, recorder, _ = build(args)
    print(connect_help(outs, listens, vehicle.system_id, vehicle.signing is not None), flush=True)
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
