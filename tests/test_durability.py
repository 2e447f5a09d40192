"""Nothing acknowledged is lost: kill -9 while setting parameters; corrupt files at start."""

import random
import signal
import subprocess
import sys
import time

import pytest

from autopilot.params import read_param_file
from mavlink_io.params_proto import ParamStore
from tests.conftest import ROOT, connect, free_udp_port


def test_corrupt_file_falls_back_to_backup_then_defaults(tmp_path):
    store = ParamStore(tmp_path / "p.parm")
    store.save({"POS_X_KP": 11.0})
    store.save({"POS_X_KP": 12.0})  # the 11.0 file becomes the backup
    assert read_param_file(store.backup) == {"POS_X_KP": 11.0}
    store.path.write_text("POS_X_KP 12.0\nPOS_Y_K")  # half-written garbage
    values, warning = store.load()
    assert values == {"POS_X_KP": 11.0} and "using backup" in warning
    store.backup.write_bytes(b"\x00\xff garbage")
    values, warning = store.load()
    assert values == {} and "starting from defaults" in warning
    # a bad file is never backed up over a good backup
    store.backup.write_text("POS_X_KP 11.0\n")
    store.save({"POS_X_KP": 13.0})
    assert read_param_file(store.backup) == {"POS_X_KP": 11.0}


@pytest.mark.slow
def test_corrupt_file_at_start_is_reported(tmp_path):
    (tmp_path / "quad-sitl-sys1.parm").write_text("POS_X_KP not-a-number\n")
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "tools.cli",
            "run",
            "--state-dir",
            str(tmp_path),
            "--duration",
            "0.5",
            "--quiet",
            "--out",
            f"udp:127.0.0.1:{free_udp_port()}",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 0
    assert "unreadable" in r.stderr and "starting from defaults" in r.stderr


@pytest.mark.slow
def test_parameters_survive_kill_9_at_any_moment(vehicle, tmp_path):
    rng = random.Random(1)
    file = tmp_path / "quad-sitl-sys1.parm"
    value = 20.0
    kills = 0
    for _ in range(8):
        v = vehicle("--quiet", port=free_udp_port())
        m = connect(v.port)
        acked, sent = [], []
        deadline = time.monotonic() + rng.uniform(0.3, 1.2)
        while time.monotonic() < deadline:  # hammer PARAM_SET, each value larger than the last
            value += 0.25
            sent.append(value)
            m.mav.param_set_send(m.target_system, 1, b"POS_Z_KP", value, 9)
            echo = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.05)
            if echo is not None and echo.param_id == "POS_Z_KP":
                acked.append(echo.param_value)
        v.proc.send_signal(signal.SIGKILL)
        v.proc.wait(10)
        kills += 1
        m.close()
        saved = read_param_file(file)["POS_Z_KP"]  # always parses
        assert acked, "no PARAM_SET was acknowledged before the kill"
        assert saved >= max(acked), (saved, max(acked))  # nothing acknowledged was lost
        assert saved in sent
        v2 = vehicle("--quiet", port=free_udp_port())
        m2 = connect(v2.port)
        m2.mav.param_request_read_send(m2.target_system, 1, b"POS_Z_KP", -1)
        echo = m2.recv_match(type="PARAM_VALUE", blocking=True, timeout=3)
        assert echo.param_value == pytest.approx(saved)
        v2.stop()
        m2.close()
        value = saved
    assert kills == 8
