"""The robust compensator the paper's conclusion asks for: a low-pass disturbance observer.

Per channel, after Liu, Li & Zuo (2016), the paper's reference [15]: with the channel written
as y'' = b(u + q) (eq. 4, b known nominally), the equivalent disturbance is estimated through
F(s) = f²/(s+f)² from the measured output and the applied input,

    q_hat = F(s)·(s²/b)·y - F(s)·u,

and subtracted from the control input. F(s)·s² = f² - f²(2fs + f²)/(s+f)² is proper, so the
output is never differentiated.

*Discretisation.* Both paths are one two-input state-space system, discretised by zero-order
hold at the loop's own rate (``scipy.signal.cont2discrete``). The u path, F(s), is strictly
proper, so its discrete form has no direct feedthrough: q_hat at tick k depends on u up to
tick k-1 only. The control computed at tick k therefore never depends on itself, and there is
no algebraic loop. The y path has a direct term f²/b, which is fine: y is measured.

*What limits f.* The sample rate: f·T must stay well below 1 for the discrete observer to
behave like F (f ≲ 0.2/T: 50 rad/s at the 250 Hz position loop, 100 rad/s at the 500 Hz
attitude loop). Noise: the y path amplifies measurement noise by up to f²/b at high
frequency (the simulation has none; a real vehicle does). For the position channels, the
inner attitude loop's bandwidth: the compensation acts through the attitude reference, so
asking for more than the attitude loop can follow only adds lag.
"""

from __future__ import annotations

import numpy as np


class DisturbanceObserver:
    """One channel: ``update(y, u_prev)`` returns q_hat in the units of the channel's input."""

    def __init__(self, f: float, b: float, dt: float) -> None:
        if not (f > 0 and b != 0 and dt > 0):
            raise ValueError("observer needs f > 0, b != 0 and dt > 0")
        self.f, self.b, self.dt = f, b, dt
        # Two state pairs, one per path, each a realisation of 1/(s+f)² (see _discretise).
        self._Ad, self._Bd, self._Cu, self._Cy, self._Dy = _discretise(f, dt)
        self.x = np.zeros(4)  # [x_y1, x_y2, x_u1, x_u2]

    def reset(self, y: float, u: float) -> None:
        """Start at rest with the output at ``y`` and the input at ``u``."""
        # steady state of F: x1 = v/f², x2 = 0 for both paths
        # At rest both paths are in steady state: x1 = input/f², x2 = 0. F·s² of a constant is
        # 0 and F of a constant u is u, so q_hat starts at -u (y'' = 0 = b(u + q)).
        f2 = self.f * self.f
        self.x = np.array([y / f2, 0.0, u / f2, 0.0])

    def update(self, y: float, u_prev: float) -> float:
        """q_hat for the output ``y`` measured now and the input applied since the last tick."""
        x = self.x
        q = (self._Dy * y + self._Cy @ x[:2]) / self.b - self._Cu @ x[2:]
        self.x = self._Ad @ x + self._Bd @ np.array([y, u_prev])
        return float(q)


def _discretise(f: float, dt: float):
    """ZOH discretisation of the two paths; returns (Ad, Bd, Cu, Cy, Dy)."""
    from scipy import signal  # 1 s to import: only when an observer is switched on

    f2 = f * f
    A2 = np.array([[0.0, 1.0], [-f2, -2.0 * f]])
    B2 = np.array([[0.0], [1.0]])
    # u path: F(s) = f²/(s+f)²: C = [f², 0], D = 0.
    Cu = np.array([[f2, 0.0]])
    # y path: F(s)s² = f² - f²(2f s + f²)/(s+f)²: with state of 1/(s+f)² driven by y,
    # C = [-f⁴, -2f³], D = f².
    Cy = np.array([[-f2 * f2, -2.0 * f2 * f]])
    Ad2, Bd2, _, _, _ = signal.cont2discrete((A2, B2, Cu, np.zeros((1, 1))), dt, method="zoh")
    Ad = np.zeros((4, 4))
    Ad[:2, :2] = Ad2
    Ad[2:, 2:] = Ad2
    Bd = np.zeros((4, 2))
    Bd[:2, 0] = Bd2[:, 0]
    Bd[2:, 1] = Bd2[:, 0]
    return Ad, Bd, Cu[0], Cy[0], f2
