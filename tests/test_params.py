"""The parameter table: names, ranges, refusals, files."""

import math
import os

import pytest
from quad_sitl.autopilot.params import (
    GAIN_NAMES,
    PARAMS,
    ParameterError,
    ParameterSet,
    parse_assignments,
    read_param_file,
    write_param_file,
)


def test_the_twelve_gains_and_table_i_defaults():
    assert GAIN_NAMES == (
        "POS_X_KP",
        "POS_X_KD",
        "POS_Y_KP",
        "POS_Y_KD",
        "POS_Z_KP",
        "POS_Z_KD",
        "ATT_ROLL_KP",
        "ATT_ROLL_KD",
        "ATT_PITCH_KP",
        "ATT_PITCH_KD",
        "ATT_YAW_KP",
        "ATT_YAW_KD",
    )
    p = ParameterSet()
    assert [p[n] for n in GAIN_NAMES] == [13, 3, 8, 2.5, 13, 3, 7.5, 1, 8, 2.5, 13, 2]


def test_every_parameter_is_well_formed():
    for s in PARAMS:
        assert s.name.isupper() and len(s.name) <= 16
        assert s.minimum <= s.default <= s.maximum
        assert s.kind in (int, float) and s.description


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, -1.0, 1001.0, "abc"])
def test_refused_values_name_the_parameter_and_range_and_change_nothing(value):
    p = ParameterSet()
    v0 = p.version
    with pytest.raises(ParameterError) as e:
        p.set("POS_X_KP", value)
    assert "POS_X_KP" in str(e.value)
    if not isinstance(value, str):
        assert "[0, 1000]" in str(e.value)
    assert p["POS_X_KP"] == 13.0 and p.version == v0


def test_unknown_name_and_integer_parameters():
    p = ParameterSet()
    with pytest.raises(ParameterError, match="unknown parameter 'NOPE'"):
        p.set("NOPE", 1)
    with pytest.raises(ParameterError, match="not an integer"):
        p.set("SIM_RATE_HZ", 1000.5)
    assert p.set("pos_x_kp", "20") == 20.0  # case-insensitive, strings from the command line


def test_cross_parameter_rules_are_atomic():
    p = ParameterSet()
    with pytest.raises(ParameterError, match="ATT_RATE_HZ 300 must divide SIM_RATE_HZ 1000"):
        p.update({"ATT_RATE_HZ": 300, "POS_X_KP": 1.0})
    assert p["POS_X_KP"] == 13.0 and p["ATT_RATE_HZ"] == 500
    p.update({"SIM_RATE_HZ": 2000, "ATT_RATE_HZ": 1000, "POS_RATE_HZ": 500})
    assert p.version == 1


def test_assignments_from_the_command_line():
    assert parse_assignments(["POS_Z_KP=35", "dist_kind=3"]) == {"POS_Z_KP": 35.0, "DIST_KIND": 3}
    with pytest.raises(ParameterError, match="NAME=VALUE"):
        parse_assignments(["POS_Z_KP"])


def test_param_file_round_trip_and_atomic_write(tmp_path):
    path = tmp_path / "gains.parm"
    values = ParameterSet({"POS_X_KP": 20.5, "DIST_SEED": 7}).as_dict()
    write_param_file(path, values, header="test")
    assert read_param_file(path) == values
    assert not [f for f in os.listdir(tmp_path) if f.endswith(".tmp")]


def test_param_file_errors_give_file_and_line(tmp_path):
    path = tmp_path / "bad.parm"
    path.write_text("# MAVProxy file\nPOS_X_KP 13\nPOS_Y_KP,nan\n")
    with pytest.raises(ParameterError, match=r"bad.parm:3: POS_Y_KP: nan is not finite"):
        read_param_file(path)
    path.write_text("POS_X_KP\n")
    with pytest.raises(ParameterError, match=r"bad.parm:1: expected 'NAME VALUE'"):
        read_param_file(path)
    with pytest.raises(ParameterError, match="does not exist"):
        read_param_file(tmp_path / "missing.parm")
