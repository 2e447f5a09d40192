"""Fixed-step fourth-order Runge-Kutta, with inputs held over the step (zero-order hold)."""

from __future__ import annotations

from collections.abc import Callable, Sequence

Derivative = Callable[..., Sequence[float]]


def rk4_step(f: Derivative, t: float, x: Sequence[float], dt: float, *args: object) -> tuple:
    """Advance ``x`` by ``dt`` seconds through ``f(t, x, *args)``; returns the new state tuple."""
    # zip without strict=True and a list made into the tuple: this runs every physics tick on
    # the readable path, and both cost a sixth of it (measured); f returns len(x) values.
    h2 = 0.5 * dt
    k1 = f(t, x, *args)
    k2 = f(t + h2, [xi + h2 * ki for xi, ki in zip(x, k1)], *args)  # noqa: B905
    k3 = f(t + h2, [xi + h2 * ki for xi, ki in zip(x, k2)], *args)  # noqa: B905
    k4 = f(t + dt, [xi + dt * ki for xi, ki in zip(x, k3)], *args)  # noqa: B905
    h6 = dt / 6.0
    return tuple([xi + h6 * (a + 2.0 * b + 2.0 * c + d)
                  for xi, a, b, c, d in zip(x, k1, k2, k3, k4)])  # noqa: B905  # fmt: skip
