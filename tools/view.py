"""``quad-sitl view``: a live view of reference against response, in the browser.

A ground station of its own on ``--master`` (default ``udpin:127.0.0.1:14570``, a port no
vehicle sends to unasked), so it runs beside QGroundControl or MAVProxy on 14550. Point a
vehicle at it with ``quad-sitl run --out udp:127.0.0.1:14550 --out udp:127.0.0.1:14570``,
or start both at once with ``quad-sitl run --view``.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import importlib.util
import signal
import sys

from quad_sitl.sitl.errors import InputError

VIEW_PORT = 14570  # the MAVLink port the view listens on by default
HTTP_PORT = 8765  # the page's port by default
INSTALL_HINT = "quad-sitl view needs websockets: pip install 'quad-sitl[view]'"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--master",
        default=f"udpin:127.0.0.1:{VIEW_PORT}",
        metavar="ADDRESS",
        help=f"MAVLink address, as pymavlink takes it (default udpin:127.0.0.1:{VIEW_PORT})",
    )
    p.add_argument(
        "--port",
        type=int,
        default=HTTP_PORT,
        metavar="N",
        help=f"HTTP port of the page (default {HTTP_PORT}; 0 picks a free one)",
    )
    p.add_argument(
        "--allow-remote",
        action="append",
        default=[],
        metavar="NAME",
        help="serve on every interface, to browsers that reach this machine by NAME (a host "
        "name or address; repeatable). Anyone who reaches it can fly",
    )
    p.add_argument(
        "--signing-key",
        metavar="FILE",
        help="sign with the key of this passphrase file, as 'quad-sitl run --signing-key'",
    )
    p.add_argument(
        "--airframe",
        metavar="FILE.toml",
        help="airframe of the poles and margins (default Luukkonen 2011)",
    )


def cmd_view(args: argparse.Namespace) -> int:
    if importlib.util.find_spec("websockets") is None:
        raise InputError(INSTALL_HINT)
    from quad_sitl.mavlink_io.signing import read_key_file
    from quad_sitl.sitl.airframe import Airframe, load_airframe
    from quad_sitl.tools.view_server import ViewServer
    from quad_sitl.tools.view_station import Station

    if not 0 <= args.port <= 65535:
        raise InputError(f"--port must be in 0..65535, got {args.port}")
    if not args.allow_remote and not _loopback_master(args.master):
        raise InputError(f"--master {args.master}: not a loopback address (add --allow-remote)")
    for name in args.allow_remote:
        if not name or (any(c in name for c in "/:@ ") and not _ipv6(name)):
            raise InputError(f"--allow-remote {name!r}: give a host name or an address")
    key = read_key_file(args.signing_key) if args.signing_key else None
    airframe = load_airframe(args.airframe) if args.airframe else Airframe()
    try:
        station = Station(args.master, key)
    except OSError as exc:
        raise InputError(f"--master {args.master}: cannot open: {exc}") from None
    host = "0.0.0.0" if args.allow_remote else "127.0.0.1"
    server = ViewServer(station, host, args.port, tuple(args.allow_remote), airframe)
    return asyncio.run(_serve(server, args.master))


async def _serve(server, master: str) -> int:
    task = asyncio.create_task(server.run())
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, task.cancel)
    ready = asyncio.create_task(server.ready.wait())
    await asyncio.wait({task, ready}, return_when=asyncio.FIRST_COMPLETED)
    if task.done():  # it could not listen
        exc = task.exception()
        raise InputError(f"quad-sitl view: cannot serve on port {server.port}: {exc}")
    print(f"quad-sitl view: {server.url} (MAVLink on {master})", flush=True)
    for url in server.remote_urls:
        print(f"quad-sitl view: also {url}", flush=True)
    with contextlib.suppress(asyncio.CancelledError):
        await task
    return 0


def _ipv6(name: str) -> bool:
    import ipaddress

    try:
        return ipaddress.ip_address(name.strip("[]")).version == 6
    except ValueError:
        return False


def _loopback_master(master: str) -> bool:
    parts = master.split(":")
    return len(parts) >= 2 and (
        parts[1] in ("127.0.0.1", "localhost") or parts[1].startswith("127.")
    )


if __name__ == "__main__":
    from quad_sitl.tools.cli import main

    sys.exit(main(["view", *sys.argv[1:]]))
