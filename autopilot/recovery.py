"""Recovery from large errors: when the cascade is guaranteed to have converged.

Two mechanisms keep the paper's cascade out of the deep saturation where Table I's gains
oscillate (docs/recovery.md has the analysis):

- every entry into position control starts the shaped reference from the vehicle's own
  position, velocity and acceleration (``Cascade.start_from``), so a mode or setpoint change
  while moving never leaves the reference standing beside a fast vehicle;
- the leash (``position.leash_scale``, ``POS_LEASH``) keeps the position PD's tilt demand at
  most POS_LEASH·ATT_TILT_MAX by pulling the reference toward the vehicle, so the square-root
  shaper, whose acceleration the vehicle can always follow, brings it to its target.

After that the vehicle converges to its reference by ``convergence_bound``: the time the shaper
needs to bring its reference to rest at the target from where it started
(``AxisShaper.arrival_bound``, from the limits WPNAV_SPEED, WPNAV_SPEED_UP and _DN, and
POS_ACC_MAX), plus the time the
linear cascade needs to close its tracking error: six time constants of its slowest pole
(``tracking_time``), which leaves under 0.3 % of a linear error.
"""

from __future__ import annotations

from collections.abc import Sequence

from quad_sitl.autopilot.cascade import Cascade
from quad_sitl.autopilot.gains import Gains, Limits
from quad_sitl.autopilot.linear import cascade_poles
from quad_sitl.sitl.airframe import Airframe

POSITION_TOLERANCE = 0.1  # m: converged means within this of the reference...
SPEED_TOLERANCE = 0.1  # m/s: ...and at most this fast
YAW_TOLERANCE = 0.05  # rad


def tracking_time(g: Gains, lim: Limits, af: Airframe) -> float:
    """Six time constants [s] of the slowest pole of the linear x, y and z loops."""
    poles = cascade_poles(g, lim, af)
    slowest = min(-p.real for axis in ("x", "y", "z") for p in poles[axis].poles)
    if slowest <= 0.0:
        raise ValueError("the linear cascade is not stable: no convergence bound")
    return 6.0 / slowest


def convergence_bound(cascade: Cascade, target: Sequence[float], ref=None) -> float:
    """An upper bound [s] on how long the vehicle takes, from now, to be within
    ``POSITION_TOLERANCE`` of ``target`` (x, y, z [m], NWU) and within ``SPEED_TOLERANCE`` of
    rest, given the cascade's shaped reference now, on the nominal airframe without
    disturbance, under the limits ``ref`` (a ``cascade.Reference``) sets, or the cascade's.
    Call it right after an entry into position control."""
    lim = cascade.limits
    limits = cascade.limits_for(ref) if ref is not None else cascade.shaper_limits
    shaper = max(
        s.arrival_bound(t, sl) for s, t, sl in zip(cascade.shapers, target, limits, strict=True)
    )
    return shaper + tracking_time(cascade.gains, lim, cascade.airframe)


def bound_from_state(
    x: Sequence[float], target: Sequence[float], g: Gains, lim: Limits, af: Airframe
) -> float:
    """``convergence_bound`` for a vehicle in state ``x`` (12, NWU) entering position control
    now, toward ``target``: what a ground station can compute from telemetry."""
    cascade = Cascade(g, lim, af)
    cascade.start_from(x)
    return convergence_bound(cascade, target)
