"""Typed records of the controller settings, built from the parameter table."""

from __future__ import annotations

from dataclasses import dataclass

from quad_sitl.autopilot.params import SPECS, ParameterSet


def _d(name: str) -> float:
    """The parameter table's default: the records restate no number of their own."""
    return SPECS[name].default


@dataclass(frozen=True)
class Gains:
    """PD gains of eqs. (6) and (7); defaults are Table I. Field ``x_kp`` is POS_X_KP, etc."""

    x_kp: float = _d("POS_X_KP")  # rad/m, pitch reference per metre of x error
    x_kd: float = _d("POS_X_KD")  # rad·s/m
    y_kp: float = _d("POS_Y_KP")  # rad/m, roll reference per metre of y error
    y_kd: float = _d("POS_Y_KD")  # rad·s/m
    z_kp: float = _d("POS_Z_KP")  # N/m, thrust per metre of height error
    z_kd: float = _d("POS_Z_KD")  # N·s/m
    roll_kp: float = _d("ATT_ROLL_KP")  # N/rad, differential thrust per rad of roll error
    roll_kd: float = _d("ATT_ROLL_KD")  # N·s/rad
    pitch_kp: float = _d("ATT_PITCH_KP")  # N/rad
    pitch_kd: float = _d("ATT_PITCH_KD")  # N·s/rad
    yaw_kp: float = _d("ATT_YAW_KP")  # N·m/rad, yaw torque per rad of yaw error
    yaw_kd: float = _d("ATT_YAW_KD")  # N·m·s/rad

    @classmethod
    def from_params(cls, p: ParameterSet) -> Gains:
        return cls(
            x_kp=p["POS_X_KP"],
            x_kd=p["POS_X_KD"],
            y_kp=p["POS_Y_KP"],
            y_kd=p["POS_Y_KD"],
            z_kp=p["POS_Z_KP"],
            z_kd=p["POS_Z_KD"],
            roll_kp=p["ATT_ROLL_KP"],
            roll_kd=p["ATT_ROLL_KD"],
            pitch_kp=p["ATT_PITCH_KP"],
            pitch_kd=p["ATT_PITCH_KD"],
            yaw_kp=p["ATT_YAW_KP"],
            yaw_kd=p["ATT_YAW_KD"],
        )


@dataclass(frozen=True)
class Limits:
    """What the paper leaves out and a real vehicle needs (README, "Beyond the paper")."""

    tilt_max: float = _d("ATT_TILT_MAX")  # rad, limit on |phi_r| and |theta_r|
    # the limit is tilt_max·tanh(r/tilt_max); False: a clamp
    smooth_tilt: bool = bool(_d("ATT_TILT_SMOOTH"))
    thrust_min: float = _d("MIX_THR_MIN")  # fraction of maximum collective thrust
    thrust_max: float = _d("MIX_THR_MAX")  # fraction of maximum collective thrust
    # mixer: move the collective to give roll and pitch room
    attitude_first: bool = bool(_d("MIX_PRIORITY"))
    hover_feedforward: bool = bool(_d("POS_Z_FF"))  # add m·g to u_z
    tilt_compensation: bool = bool(_d("POS_Z_TILT"))  # divide u_z by cos(phi)·cos(theta)
    # attitude D term on d(i - r_i)/dt; False: on the measured rate only
    error_rate_d: bool = _d("ATT_D_MODE") == 0
    shaping: bool = bool(_d("POS_SHAPE"))  # shape position steps (autopilot/shaping.py)
    vel_xy: float = _d("WPNAV_SPEED") / 100.0  # m/s, the shaped reference's horizontal speed
    vel_up: float = _d("WPNAV_SPEED_UP") / 100.0  # m/s, its climb
    vel_dn: float = _d("WPNAV_SPEED_DN") / 100.0  # m/s, its descent
    acc_max: float = _d("POS_ACC_MAX")  # m/s², shaped reference acceleration
    # rad, the largest tilt demand of the position PD (position.leash_scale); 0: no leash
    leash: float = _d("POS_LEASH") * _d("ATT_TILT_MAX")
    comp_xy: float = 0.0  # rad/s, observer bandwidth of x and y; 0 = off
    comp_z: float = 0.0  # rad/s, of z; 0 = off
    comp_att: float = 0.0  # rad/s, of roll, pitch and yaw; 0 = off

    @classmethod
    def from_params(cls, p: ParameterSet) -> Limits:
        return cls(
            tilt_max=p["ATT_TILT_MAX"],
            smooth_tilt=bool(p["ATT_TILT_SMOOTH"]),
            thrust_min=p["MIX_THR_MIN"],
            thrust_max=p["MIX_THR_MAX"],
            attitude_first=bool(p["MIX_PRIORITY"]),
            hover_feedforward=bool(p["POS_Z_FF"]),
            tilt_compensation=bool(p["POS_Z_TILT"]),
            error_rate_d=p["ATT_D_MODE"] == 0,
            shaping=bool(p["POS_SHAPE"]),
            vel_xy=p["WPNAV_SPEED"] / 100.0,
            vel_up=p["WPNAV_SPEED_UP"] / 100.0,
            vel_dn=p["WPNAV_SPEED_DN"] / 100.0,
            acc_max=p["POS_ACC_MAX"],
            leash=p["POS_LEASH"] * p["ATT_TILT_MAX"],
            comp_xy=p["COMP_XY_F"] if p["COMP_XY"] else 0.0,
            comp_z=p["COMP_Z_F"] if p["COMP_Z"] else 0.0,
            comp_att=p["COMP_ATT_F"] if p["COMP_ATT"] else 0.0,
        )
