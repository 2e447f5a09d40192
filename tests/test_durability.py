"""Nothing acknowledged is lost: kill -9 while setting parameters; corrupt files at start."""

import pytest
from quad_sitl.autopilot.params import read_param_file
from quad_sitl.mavlink_io.params_proto import ParamStore

from tests.conftest import free_udp_port, run_cli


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
    r = run_cli(
        "run",
        "--state-dir",
        str(tmp_path),
        "--duration",
        "0.5",
        "--quiet",
        "--out",
        f"udp:127.0.0.1:{free_udp_port()}",
        timeout=30,
    )
    assert r.returncode == 0
    assert "unreadable" in r.stderr and "starting from defaults" in r.stderr


@pytest.mark.slow
def test_parameters_survive_kill_9_at_any_moment(tmp_path):
    from quad_sitl.tools.selftest import kills

    k = kills(tmp_path, rounds=8)
    assert k["kills"] == 8 and k["intact"] == 8, k["lost"]
