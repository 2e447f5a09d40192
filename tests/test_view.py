"""``quad-sitl view``: its checks in-process, its server over a real socket, and the page in
headless Chromium (Debian's ``chromium`` and ``chromium-driver``, which ``.ci/run`` installs)
against a real vehicle."""

from __future__ import annotations

import asyncio
import json
import math
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from quad_sitl.mavlink_io.links import free_udp_port
from quad_sitl.sitl.errors import InputError
from quad_sitl.tools.child import cli_command
from quad_sitl.tools.view_gains import analyse
from quad_sitl.tools.view_station import check_setting
from websockets.asyncio.client import connect as ws_connect
from websockets.exceptions import InvalidStatus

from tests.conftest import ROOT

ARTEFACTS = Path(os.environ.get("QUAD_SITL_ARTEFACTS", ROOT / "artefacts"))


# --- in-process ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "value, words",
    [
        ("12", "not a number"),
        (float("nan"), "outside"),
        (float("inf"), "outside"),
        (-1.0, "outside 0..1000"),
        (1e6, "outside 0..1000"),
        (True, "not a number"),
        (None, "not a number"),
    ],
)
def test_a_gain_that_is_not_a_number_in_range_is_refused_with_the_range(value, words):
    with pytest.raises(InputError, match=words):
        check_setting("POS_X_KP", value)


def test_only_the_gains_and_the_disturbance_can_be_set_from_the_view():
    assert check_setting("POS_X_KP", 12) == 12.0
    assert check_setting("DIST_KIND", 3) == 3.0
    with pytest.raises(InputError, match="whole number"):
        check_setting("DIST_KIND", 1.5)
    with pytest.raises(InputError, match="cannot be set"):
        check_setting("ARMING_CHECK", 0)


def test_the_analysis_marks_the_routh_condition_table_i_fails_on_x():
    a = analyse({}, _airframe())
    assert not a["routh"]["x"]["holds"] and a["routh"]["y"]["holds"]
    assert not a["routh_applies"]  # the error-rate D term is the default
    assert all(p["stable"] for p in a["poles"].values())
    # With the measured-rate D term the failing condition is the unstable x axis ...
    rate_only = analyse({"ATT_D_MODE": 1}, _airframe())
    assert rate_only["routh_applies"] and not rate_only["poles"]["x"]["stable"]
    # The paper's condition is needed, not enough: k_x^p = 9 meets it (8·3 > 2.5·9) and x is
    # still unstable, which the rest of Routh's table says; k_x^p = 5 meets both.
    for kp, paper, stable in ((9.0, True, False), (5.0, True, True), (13.0, False, False)):
        a = analyse({"ATT_D_MODE": 1, "POS_X_KP": kp}, _airframe())
        assert a["routh"]["x"]["paper"] == paper, kp
        assert a["routh"]["x"]["holds"] == a["poles"]["x"]["stable"] == stable, kp


def _airframe():
    from quad_sitl.sitl.airframe import Airframe

    return Airframe()


# --- the server over a socket, no vehicle -------------------------------------------------


class ViewProcess:
    """``quad-sitl view`` as a child process on a free page port; ``url`` from its first line."""

    def __init__(self, master_port: int, *extra: str) -> None:
        self.proc = subprocess.Popen(
            cli_command(
                "view", "--master", f"udpin:127.0.0.1:{master_port}", "--port", "0", *extra
            ),
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        line = self.proc.stdout.readline()
        assert line.startswith("quad-sitl view: http://"), line + self.proc.stderr.read()
        self.url = line.split()[2]
        self.port = int(self.url.rstrip("/").rsplit(":", 1)[1])

    def stop(self) -> None:
        self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5)


@pytest.fixture
def view():
    started = []

    def start(master_port: int, *extra: str) -> ViewProcess:
        v = ViewProcess(master_port, *extra)
        started.append(v)
        return v

    yield start
    for v in started:
        v.stop()


def test_requests_from_another_origin_or_host_are_refused(view):
    v = view(free_udp_port())

    async def probe():
        async with ws_connect(
            f"ws://127.0.0.1:{v.port}/ws", origin=f"http://127.0.0.1:{v.port}"
        ) as ws:
            hello = json.loads(await ws.recv())
            assert hello["settable"]["POS_X_KP"]["max"] == 1000
            await ws.send(json.dumps({"id": 7, "op": "arm"}))
            while "reply" not in (answer := json.loads(await ws.recv())):
                pass
            assert answer == {"reply": 7, "ok": False, "text": "no vehicle: nothing sent"}
        with pytest.raises(InvalidStatus, match="403"):
            async with ws_connect(f"ws://127.0.0.1:{v.port}/ws", origin="http://evil.example"):
                pass
        with pytest.raises(InvalidStatus, match="403"):
            async with ws_connect(f"ws://127.0.0.1:{v.port}/ws"):  # no Origin at all
                pass

    asyncio.run(probe())
    import urllib.error
    import urllib.request

    page = urllib.request.urlopen(v.url, timeout=5).read().decode()
    assert "uPlot.iife.min.js" in page
    assert urllib.request.urlopen(v.url + "vendor/uPlot.iife.min.js", timeout=5).status == 200
    rebinding = urllib.request.Request(v.url, headers={"Host": "attacker.example:80"})
    with pytest.raises(urllib.error.HTTPError, match="403"):
        urllib.request.urlopen(rebinding, timeout=5)
    with pytest.raises(urllib.error.HTTPError, match="404"):
        urllib.request.urlopen(v.url + "../pyproject.toml", timeout=5)
    assert v.proc.poll() is None


def _get(port: int, *headers: tuple[str, str], path: str = "/") -> tuple[int, str]:
    """A GET with exactly these headers (Host among them, or none), by http.client."""
    import http.client

    c = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
    try:
        c.putrequest("GET", path, skip_host=True, skip_accept_encoding=True)
        for name, value in headers:
            c.putheader(name, value)
        c.endheaders()
        r = c.getresponse()
        return r.status, r.read().decode(errors="replace")
    finally:
        c.close()


async def _ws_as(port: int, host: str, origin: str | None):
    """A websocket handshake that says Host ``host`` and Origin ``origin``, to 127.0.0.1:port
    (a page on a name that DNS rebound to loopback sends exactly these)."""
    import socket

    sock = socket.create_connection(("127.0.0.1", port), timeout=5)
    return await ws_connect(f"ws://{host}/ws", sock=sock, origin=origin)


def test_a_host_or_origin_that_only_starts_with_a_loopback_name_is_refused(view):
    """Issue 26, item 1: DNS rebinding. A Host is one of this server's names exactly."""
    v = view(free_udp_port())
    p = v.port
    for host in (f"127.0.0.1.evil.example:{p}", f"localhost.evil.example:{p}",
                 f"localhost:{p}.evil.example", f"127.0.0.1:{p + 1}", "127.0.0.1",
                 f"LOCALHOST.:{p}", f"[::1]x:{p}", f"::1:{p}"):  # fmt: skip
        status, body = _get(p, ("Host", host))
        assert status == 403 and "not mine" in body, (host, status, body)
    for host in (f"127.0.0.1:{p}", f"localhost:{p}", f"[::1]:{p}", f"LocalHost:{p}"):
        assert _get(p, ("Host", host))[0] == 200, host

    async def handshakes():
        for host in (f"127.0.0.1.evil.example:{p}", f"localhost.evil.example:{p}"):
            with pytest.raises(InvalidStatus, match="403"):
                await _ws_as(p, host, f"http://{host}")
        for origin in (f"http://localhost.evil.example:{p}", f"http://127.0.0.1:{p + 1}",
                       f"https://127.0.0.1:{p}", f"http://127.0.0.1:{p}/x", "null"):  # fmt: skip
            with pytest.raises(InvalidStatus, match="403"):
                await _ws_as(p, f"127.0.0.1:{p}", origin)
        # The same list for both: a page on localhost may open the socket on 127.0.0.1.
        ws = await _ws_as(p, f"127.0.0.1:{p}", f"http://localhost:{p}")
        assert json.loads(await ws.recv())["hello"]
        await ws.close()

    asyncio.run(handshakes())
    assert v.proc.poll() is None


def test_allow_remote_serves_the_names_it_is_given_and_no_others(view):
    v = view(free_udp_port(), "--allow-remote", "quad.example", "--allow-remote", "10.1.2.3")
    p = v.port
    assert _get(p, ("Host", f"quad.example:{p}"))[0] == 200
    assert _get(p, ("Host", f"10.1.2.3:{p}"))[0] == 200
    assert _get(p, ("Host", f"127.0.0.1:{p}"))[0] == 200
    for host in (f"quad.example.evil.example:{p}", f"10.1.2.3.evil.example:{p}", f"evil:{p}"):
        assert _get(p, ("Host", host))[0] == 403, host

    async def handshakes():
        ws = await _ws_as(p, f"quad.example:{p}", f"http://quad.example:{p}")
        assert json.loads(await ws.recv())["hello"]
        await ws.close()
        with pytest.raises(InvalidStatus, match="403"):
            await _ws_as(p, f"quad.example:{p}", f"http://quad.example.evil.example:{p}")

    asyncio.run(handshakes())


def test_two_host_headers_get_400_and_the_server_stays_up(view):
    """Issue 26, item 2 (it was HTTP 500 and a traceback)."""
    v = view(free_udp_port())
    p = v.port
    status, body = _get(p, ("Host", f"127.0.0.1:{p}"), ("Host", f"127.0.0.1:{p}"))
    assert status == 400 and "2 Host headers" in body
    status, _ = _get(p, ("Host", f"127.0.0.1:{p}"), ("Host", "evil.example"))
    assert status == 400
    assert _get(p)[0] == 400  # none at all
    status, body = _get(
        p, ("Host", f"127.0.0.1:{p}"), ("Origin", f"http://127.0.0.1:{p}"),
        ("Origin", "http://evil.example"), ("Connection", "Upgrade"), ("Upgrade", "websocket"),
        ("Sec-WebSocket-Version", "13"), ("Sec-WebSocket-Key", "dGhlIHNhbXBsZSBub25jZQ=="),
        path="/ws",
    )  # fmt: skip
    assert status == 400 and "more than one Origin" in body
    assert _get(p, ("Host", f"127.0.0.1:{p}"))[0] == 200
    assert v.proc.poll() is None


def _masked_text(text: str) -> bytes:
    """One client-to-server websocket text frame (RFC 6455: clients mask), unfragmented."""
    payload = text.encode()
    mask = os.urandom(4)
    n = len(payload)
    head = bytes([0x81]) + (bytes([0x80 | n]) if n < 126 else bytes([0x80 | 126]) + n.to_bytes(2))
    return head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload))


@pytest.mark.slow
def test_a_page_that_stops_reading_never_holds_up_another_and_is_closed(view):
    """Issue 26, item 3: the server awaited each page's send in turn, so one page that stopped
    reading froze every other once its socket filled. The stalled page is a real TCP peer that
    did the handshake with a small receive buffer and then reads nothing, while it asks for
    poles and margins 20 times a second (each answer 2 KB) as a page whose tab was frozen
    mid-edit might."""
    import base64
    import socket
    import threading

    v = view(free_udp_port())
    p = v.port
    stalled = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    stalled.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 2048)
    stalled.connect(("127.0.0.1", p))
    key = base64.b64encode(os.urandom(16)).decode()
    stalled.sendall(
        (
            f"GET /ws HTTP/1.1\r\nHost: 127.0.0.1:{p}\r\nOrigin: http://127.0.0.1:{p}\r\n"
            "Upgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Version: 13\r\n"
            f"Sec-WebSocket-Key: {key}\r\n\r\n"
        ).encode()
    )
    done = threading.Event()
    asked = []

    def ask() -> None:
        stalled.settimeout(0.2)
        while not done.wait(0.05):
            try:
                stalled.sendall(_masked_text(json.dumps({"id": len(asked), "op": "analyse",
                                                         "values": {"POS_X_KP": 5}})))  # fmt: skip
                asked.append(1)
            except TimeoutError:  # the server stopped reading it: its own requests wait
                continue
            except OSError:  # closed by the server
                return

    async def healthy(seconds: float) -> tuple[list[float], int]:
        gaps, last, n = [], None, 0
        async with ws_connect(f"ws://127.0.0.1:{p}/ws", origin=f"http://127.0.0.1:{p}") as ws:
            await ws.recv()
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                await asyncio.wait_for(ws.recv(), 2.0)  # a 2 s freeze fails here
                now = time.monotonic()
                if last is not None:
                    gaps.append(now - last)
                last, n = now, n + 1
        return gaps, n

    asker = threading.Thread(target=ask, daemon=True)
    asker.start()
    try:
        gaps, n = asyncio.run(healthy(12.0))
    finally:
        done.set()
        asker.join(5)
        stalled.close()
    assert len(asked) > 30
    assert n > 12 * 15 and max(gaps) < 0.5, (n, max(gaps))  # frames at 25 Hz throughout
    v.stop()
    err = v.proc.stderr.read()
    assert "read nothing for 5 s; closed it" in err, err


def test_a_master_off_loopback_is_refused_without_allow_remote():
    out = subprocess.run(
        cli_command("view", "--master", "udpin:0.0.0.0:14570"),
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 2 and "not a loopback address" in out.stderr


# --- against a vehicle ------------------------------------------------------------------------


@pytest.mark.slow
def test_a_vehicle_that_stops_sending_is_lost_within_3_s_and_found_again(vehicle, view, tmp_path):
    v = vehicle("--quiet")
    page = view(v.port)

    async def frames(until, timeout):
        async with ws_connect(
            f"ws://127.0.0.1:{page.port}/ws", origin=f"http://127.0.0.1:{page.port}"
        ) as ws:
            await ws.recv()
            end = time.monotonic() + timeout
            while time.monotonic() < end:
                f = json.loads(await ws.recv())
                if "reply" not in f and until(f):
                    return time.monotonic()
        raise AssertionError("timed out")

    asyncio.run(frames(lambda f: f["connected"], 15))
    v.proc.send_signal(signal.SIGSTOP)
    stopped = time.monotonic()
    try:
        lost = asyncio.run(frames(lambda f: f["lost"] and not f["connected"], 10))
    finally:
        v.proc.send_signal(signal.SIGCONT)
    assert lost - stopped < 3.5  # 3 s, and a frame period, and the scheduler's slack
    asyncio.run(frames(lambda f: f["connected"] and not f["lost"], 10))


def _chromium():
    browser, driver = shutil.which("chromium"), shutil.which("chromedriver")
    if browser and driver:
        return browser, driver
    if os.environ.get("CI"):
        pytest.fail("chromium and chromium-driver are missing: .ci/run installs them with apt-get")
    pytest.skip("no chromium here: apt-get install chromium chromium-driver")


@pytest.fixture
def browser():
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    binary, driver = _chromium()
    options = webdriver.ChromeOptions()
    options.binary_location = binary
    for arg in (
        "--headless=new",
        "--no-sandbox",
        "--disable-dev-shm-usage",
        "--window-size=1500,1150",
        "--disable-gpu",
    ):
        options.add_argument(arg)
    b = webdriver.Chrome(options=options, service=Service(driver))
    yield b
    b.quit()


def _wait(what: str, predicate, timeout: float, poll: float = 0.1):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = predicate()
        if value:
            return value
        time.sleep(poll)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.mark.slow
@pytest.mark.xdist_group("cores")
def test_the_page_flies_a_step_and_tunes_a_gain_in_a_real_browser(vehicle, view, browser):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys
    from selenium.webdriver.support.ui import Select

    v = vehicle("--quiet")
    page = view(v.port)
    browser.get(page.url)
    js = browser.execute_script

    def type_into(element, typed: str) -> None:  # as a user: click, select all, type
        element.click()
        element.send_keys(Keys.CONTROL, "a")
        element.send_keys(typed)

    def text(element_id: str) -> str:  # read afresh: the page rebuilds some elements each frame
        return js(
            "const e = document.getElementById(arguments[0]); return e ? e.textContent : ''",
            element_id,
        )

    _wait("the vehicle", lambda: "connected" in text("link"), 15)

    # The page's own functions (view.js), in the browser that runs them.
    spec = {"min": 0, "max": 1000, "int": False}
    assert js("return QuadView.checkSetting('POS_X_KP', '12.5', arguments[0])", spec) == {
        "ok": True,
        "value": 12.5,
    }
    for typed in ("abc", "NaN", "1e400", "", "12,5", "-1", "1001"):
        r = js("return QuadView.checkSetting('POS_X_KP', arguments[1], arguments[0])", spec, typed)
        assert not r["ok"] and "range 0..1000" in r["error"], (typed, r)
    assert js("return QuadView.toFrame('z', -2, 'paper')") == 2
    assert js("return QuadView.toFrame('pitch', 0.1, 'ned')") == 0.1
    assert js("const b=[[0,10,25],[1,2,3]]; QuadView.trimWindow(b, 20); return b") == [
        [10, 25],
        [2, 3],
    ]

    # The plots move: the frames come at FRAME_HZ and are drawn, the time axis advances
    # (read once the buffers hold a frame: the hello, and a reset frame, empty them).
    _wait("a frame in the plots", lambda: js("return QuadView.state.pos[0].length > 0"), 10)
    frames0, draws0, t0 = js(
        "const s=QuadView.state; return [s.stats.frames, s.stats.draws, s.pos[0].at(-1)]"
    )
    time.sleep(2.0)
    frames1, draws1, t1 = js(
        "const s=QuadView.state; return [s.stats.frames, s.stats.draws, s.pos[0].at(-1)]"
    )
    assert (draws1 - draws0) / 2.0 >= 20, (frames1 - frames0, draws1 - draws0)
    assert t1 > t0 + 1.5

    # A gain typed as text is refused in the page, with the range, and nothing is sent.
    gain = browser.find_element(By.ID, "in-POS_X_KP")
    type_into(gain, "fast")
    browser.find_element(By.ID, "set-POS_X_KP").click()
    assert "range 0..1000" in text("msg-POS_X_KP")
    time.sleep(0.5)
    assert js("return QuadView.state.params.POS_X_KP") == 13.0
    assert "POS_X_KP" not in js("return QuadView.state.stats.echoes")
    # A valid one goes out as PARAM_SET and the vehicle's PARAM_VALUE echo shows in the page;
    # the analysis beside it follows the typed value before it is sent.
    type_into(gain, "5")
    _wait("the Routh condition to hold", lambda: "holds" in text("routh-x"), 5)
    browser.find_element(By.ID, "set-POS_X_KP").click()
    _wait("the echo", lambda: text("echo-POS_X_KP") == "5", 5)
    assert js("return QuadView.state.stats.echoes.POS_X_KP") == 5
    type_into(gain, "13")
    browser.find_element(By.ID, "set-POS_X_KP").click()
    _wait("the echo", lambda: text("echo-POS_X_KP") == "13", 5)

    # Fly: GUIDED, arm, take off, then a step in x, through the page's buttons.
    Select(browser.find_element(By.ID, "mode-select")).select_by_visible_text("GUIDED")
    browser.find_element(By.CSS_SELECTOR, "button[data-op=mode]").click()
    _wait("GUIDED", lambda: "GUIDED" in text("mode"), 5)
    browser.find_element(By.CSS_SELECTOR, "button[data-op=arm]").click()
    _wait("armed", lambda: text("armed") == "ARMED", 5)
    browser.find_element(By.CSS_SELECTOR, "button[data-op=takeoff]").click()
    # z in the paper's frame is up: the takeoff reaches 2 m
    _wait("the takeoff", lambda: (js("return -QuadView.state.pos[6].at(-1)") or 0) > 1.9, 20)
    time.sleep(3.0)
    browser.find_element(By.ID, "step-x").click()
    try:
        _wait("the x step", lambda: "x, 1.000" in text("metrics"), 5)
    except AssertionError:
        print("DEBUG", text("metrics"), text("events"))
        raise
    settled = _wait(
        "the step to settle",
        lambda: js("return document.getElementById('metrics').dataset.settling"),
        20,
    )
    assert 0.5 < float(settled) < 8.0
    x = js("return QuadView.state.pos[2].at(-1)")
    assert abs(x - 1.0) < 0.05
    time.sleep(2.0)  # let the plot show the settled step
    ARTEFACTS.mkdir(parents=True, exist_ok=True)
    browser.save_screenshot(str(ARTEFACTS / "view.png"))
    assert (ARTEFACTS / "view.png").stat().st_size > 20_000

    # The disturbance switch: refused as text, then DIST_MAG and DIST_KIND set and echoed.
    mag = browser.find_element(By.ID, "DIST_MAG")
    type_into(mag, "lots")
    browser.find_element(By.ID, "dist-apply").click()
    assert "DIST_MAG" in text("dist-msg") and "range 0.." in text("dist-msg")
    type_into(mag, "100")
    Select(browser.find_element(By.ID, "DIST_KIND")).select_by_visible_text("random")
    browser.find_element(By.ID, "dist-apply").click()
    _wait("the disturbance echo", lambda: text("dist-msg") == "DIST_KIND = 3", 5)
    assert js("return QuadView.state.stats.echoes") | {"DIST_MAG": 100} == js(
        "return QuadView.state.stats.echoes"
    )
    assert v.proc.poll() is None and page.proc.poll() is None


async def _frames_until(port: int, until, timeout: float, send: dict | None = None) -> dict:
    """The first frame of the view on ``port`` for which ``until(frame)`` holds; ``send`` goes
    up once the vehicle is connected."""
    origin = f"http://127.0.0.1:{port}"
    async with ws_connect(f"ws://127.0.0.1:{port}/ws", origin=origin) as ws:
        await ws.recv()
        end = time.monotonic() + timeout
        sent = send is None
        while time.monotonic() < end:
            f = json.loads(await ws.recv())
            if "reply" in f:
                continue
            if not sent and f["connected"]:
                await ws.send(json.dumps(send))
                sent = True
            if sent and until(f):
                return f
    raise AssertionError("timed out")


def _echo(name: str, value: float):
    return lambda f: any(
        e["kind"] == "echo" and e["name"] == name and e["value"] == value for e in f["events"]
    )


@pytest.mark.slow
def test_the_view_signs_like_any_client(vehicle, view, tmp_path):
    key = tmp_path / "key.txt"
    key.write_text("a view passphrase\n")
    v = vehicle("--quiet", "--signing-key", str(key))
    signed = view(v.port, "--signing-key", str(key))
    request = {"id": 1, "op": "set", "name": "POS_X_KP", "value": 12.0}
    asyncio.run(_frames_until(signed.port, _echo("POS_X_KP", 12.0), 15, request))
    signed.stop()
    # Without the key, reads are answered (as ArduPilot answers them) and the PARAM_SET is
    # refused, which the vehicle says and the page shows.
    unsigned = view(v.port)
    request["value"] = 11.0

    def refused(f):
        return any("PARAM_SET rejected: unsigned" in e.get("text", "") for e in f["events"])

    asyncio.run(_frames_until(unsigned.port, refused, 15, request))
    frame = asyncio.run(_frames_until(unsigned.port, lambda f: "POS_X_KP" in f["params"], 10))
    assert frame["params"]["POS_X_KP"] == 12.0


# --- the station's logic, through an in-memory buffer ------------------------------------------


HB = (129, 4, 4, 3)  # base mode armed + custom, GUIDED, system status, MAVLink version


class _Vehicle:
    """Messages as vehicle 1/1 sends them, encoded and decoded through a buffer, so that the
    station sees real headers without a socket."""

    def __init__(self) -> None:
        from pymavlink.dialects.v20 import ardupilotmega as mav

        self.M = mav
        self.tx = mav.MAVLink(None, srcSystem=1, srcComponent=1)
        self.rx = mav.MAVLink(None)

    def __call__(self, name: str, *fields):
        msg = getattr(self.M, f"MAVLink_{name}_message")(*fields)
        return self.rx.parse_char(msg.pack(self.tx))


@pytest.fixture
def station():
    from quad_sitl.tools.view_station import Station

    s = Station(f"udpin:127.0.0.1:{free_udp_port()}")
    yield s
    s.conn.close()


def test_a_jump_of_the_position_target_starts_a_step_measured_as_the_paper_does(station):
    from quad_sitl.autopilot.metrics import step_metrics

    v = _Vehicle()
    M = v.M
    station._handle(
        v("heartbeat", M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA, 129, 4, 4, 3)
    )
    assert station.target == (1, 1) and station.connected
    ts, xs = [], []
    for k in range(300):  # 6 s at 50 Hz; the target jumps from 0 to 2 m north at t = 1 s
        t = k * 0.02
        target = 2.0 if t >= 1.0 else 0.0
        x = 0.0 if t < 1.0 else 2.0 * (1 - (1 + 4 * (t - 1)) * math.exp(-4 * (t - 1)))
        station._handle(v("position_target_local_ned", round(t * 1000), 1, 0b1111_1111_1000,
                          target, 0, -2, 0, 0, 0, 0, 0, 0, 0, 0))  # fmt: skip
        station._handle(v("local_position_ned", round(t * 1000), x, 0, -2, 0, 0, 0))
        if t >= 1.0:
            ts.append(t - 1.0)
            xs.append(x)
    m = station.metrics
    assert m["axis"] == "x" and m["amplitude"] == 2.0
    # the first sample after the jump still pairs the old response with the new reference
    want = step_metrics(np.array(ts), np.array(xs), 2.0, 0.0)
    assert m["settling_time_s"] == pytest.approx(want.settling_time_s, abs=0.03)
    assert m["rise_time_s"] == pytest.approx(want.rise_time_s, abs=0.03)
    assert m["overshoot_pct"] == pytest.approx(0.0)
    assert station.pos_rows[-1][1:3] == pytest.approx((2.0, xs[-1]), abs=1e-6)  # float32
    # a reboot (the clock goes back) drops the window and the step
    epoch = station.epoch
    station._handle(v("local_position_ned", 100, 0, 0, 0, 0, 0, 0))
    assert station.epoch == epoch + 1 and station.metrics is None and len(station.pos_rows) == 1


def test_the_mission_and_fence_come_down_item_by_item_and_are_placed_around_home(station):
    v = _Vehicle()
    M = v.M
    station._handle(
        v("heartbeat", M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA, 129, 4, 4, 3)
    )
    station._handle(
        v("home_position", -353632610, 1491652300, 584000, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0)
    )
    station._handle(v("mission_count", 255, 190, 2, M.MAV_MISSION_TYPE_MISSION))
    for seq, lat in ((0, -353632610), (1, -353632610 + 900)):  # 900e-7 degrees: 10.0 m north
        station._handle(v("mission_item_int", 255, 190, seq, 3, 16, 0, 1, 0, 0, 0, 0,
                          lat, 1491652300, 10, M.MAV_MISSION_TYPE_MISSION))  # fmt: skip
    assert station.mission == [pytest.approx((10.0, 0.0), abs=0.02)]
    assert M.MAV_MISSION_TYPE_MISSION not in station._downloads
    # an item out of order is not taken
    station._handle(v("mission_count", 255, 190, 1, M.MAV_MISSION_TYPE_FENCE))
    station._handle(v("mission_item_int", 255, 190, 3, 0, 5003, 0, 0, 50, 0, 0, 0,
                      -353632610, 1491652300, 0, M.MAV_MISSION_TYPE_FENCE))  # fmt: skip
    assert station.fence == {"polygon": [], "circles": []}
    station._handle(v("mission_item_int", 255, 190, 0, 0, 5003, 0, 0, 50, 0, 0, 0,
                      -353632610, 1491652300, 0, M.MAV_MISSION_TYPE_FENCE))  # fmt: skip
    assert station.fence["circles"] == [(0.0, 0.0, 50.0)]


def test_messages_from_another_system_or_a_ground_station_are_not_the_vehicle(station):
    v = _Vehicle()
    M = v.M
    gcs = v("heartbeat", M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 4)
    station._handle(gcs)
    assert station.target is None
    with pytest.raises(InputError, match="no vehicle"):
        station.request({"op": "arm"})


def test_the_echo_of_a_param_set_is_its_own_value_not_one_of_the_list_still_coming():
    from quad_sitl.tools.view_station import ECHO_WAIT_S, Station

    now = [100.0]
    station = Station(f"udpin:127.0.0.1:{free_udp_port()}", clock=lambda: now[0])
    try:
        v = _Vehicle()
        M = v.M
        station._handle(v("heartbeat", M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA, *HB))

        def value(name: str, x: float):
            station._handle(v("param_value", name.encode(), x, M.MAV_PARAM_TYPE_REAL32, 60, 3))

        def echoes():
            return [(e["name"], e["value"]) for e in station.events if e["kind"] == "echo"]

        station.request({"op": "set", "name": "POS_X_KP", "value": 12.0})
        value("POS_X_KP", 13.0)  # the list asked for at connect, sent before the set arrived
        station.poll()
        assert echoes() == []
        value("POS_X_KP", 12.0)
        assert echoes() == [("POS_X_KP", 12.0)]
        # A set the vehicle refuses is answered with the value it kept: that is the echo, once
        # the value asked for has had ECHO_WAIT_S to come.
        station.request({"op": "set", "name": "POS_Y_KP", "value": 11.0})
        value("POS_Y_KP", 13.0)
        now[0] += ECHO_WAIT_S * 0.5
        station.poll()
        assert echoes() == [("POS_X_KP", 12.0)]
        now[0] += ECHO_WAIT_S
        station.poll()
        assert echoes() == [("POS_X_KP", 12.0), ("POS_Y_KP", 13.0)]
        # No answer at all is said, not waited on for ever.
        station.request({"op": "set", "name": "POS_Z_KP", "value": 5.0})
        now[0] += 10.0
        station.last_seen = now[0]
        station.poll()
        assert "PARAM_SET POS_Z_KP: no answer from the vehicle" in station.events[-1]["text"]
    finally:
        station.conn.close()
