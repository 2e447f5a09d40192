"""The compiled chunk: a vehicle's cascade and plant for several physics ticks in one call.

``Simulation(backend="compiled")`` flies the ticks between two mode updates (at most
``MODE_PERIOD_TICKS``) through the batch stepper's compiled tick (``autopilot/batch.py``:
eq. 6, eq. 7, the mixer, the compensator, RK4 and the ground), with every reference kind of
``cascade.Reference``. Between chunks the Python objects hold the truth: the state is copied
into one row before the call and back after it, so that the modes, the telemetry and a
switch back to the readable path see the shapers, targets and observers exactly as the
Python cascade would have left them.

A chunk is flown only where it is the same arithmetic as the Python path on the compiled
plant step (``backend="numba"``); elsewhere the tick is the Python one (``eligible``). The
exceptions, each rare and each a tick or a few: the linear model (SIM_MODEL 1, flown in
Python), loop rates changed since boot (they take effect at reboot), and the first tick of
a compensator just reset, whose observers start from that tick's state.
``tests/test_chunk.py`` holds the two paths together, through the MAVLink vehicle, per mode.

Contract: ``Chunk.fly(sim, n)`` advances ``sim`` by ``n`` ticks with its reference and
parameters held, as ``n`` calls of ``sim.step()`` would, less the battery, which the caller
steps at its own period (a chunk never crosses it).
"""

from __future__ import annotations

import math
import operator

import numba
import numpy as np
from quad_sitl.autopilot import batch
from quad_sitl.autopilot.batch import (
    APPLIED,
    ARMED,
    COMMAND,
    HAS_PSI_R,
    HAS_T_POS,
    IMPACT,
    N_STATE,
    OBS,
    OMEGA,
    PLANT,
    PSI_R,
    SHAPER,
    T_POS,
    TARGET,
    TICK,
    U_THEN,
    U,
    X,
    param_row,
    put_reference_values,
    reference_values,
)
from quad_sitl.autopilot.cascade import AttitudeTarget
from quad_sitl.autopilot.compensator import CHANNELS
from quad_sitl.sitl.dynamics import rotor_inputs
from quad_sitl.sitl.jit_cache import drop_stale


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _fly(S, P, D, first, ns):
    """``ns[i]`` ticks of ``batch._tick`` on each state row ``S[i]``, with parameter row
    ``P[i]`` and disturbance table ``D[first[i]:first[i + 1]]``. One vehicle's chunk is the
    case of one row, so the vehicle and the fleet share one kernel (and one compile)."""
    q, x0, xs = np.zeros(6), np.empty(12), np.empty(12)
    for i in range(S.shape[0]):
        s, p, d = S[i], P[i], D[first[i] : first[i + 1]]
        for _ in range(ns[i]):
            batch._tick(s, p, d, q, x0, xs)


drop_stale([_fly], (*batch.SOURCES, __file__))


def warm_up() -> None:
    """Compile (or load from the cache) the chunk kernel, for the types ``Chunk.fly`` passes."""
    S, P = np.zeros((1, N_STATE)), np.zeros((1, batch.N_PARAM))
    P[0, batch.RATES : batch.RATES + 3] = (1.0, 1.0, 1e-3)
    _fly(S, P, np.zeros((1, 6)), np.array([0, 1]), np.zeros(1, dtype=np.int64))


class Chunk:
    """The row of one vehicle, reused from chunk to chunk; the parameter row is rebuilt when
    the parameters, the pack's speed limit or the disturbance change."""

    def __init__(self) -> None:
        self._S = np.zeros((1, N_STATE))  # the kernel's rows: this vehicle's alone
        self.s = self._S[0]
        self._p: np.ndarray | None = None  # the parameter row, and the kernel's view of it
        self._P: np.ndarray | None = None
        self._reference: tuple | None = None  # what the row's reference columns hold
        self._first = np.array([0, 1])  # its table's rows in D, for the kernel
        self._ns = np.zeros(1, dtype=np.int64)
        self._key: tuple | None = None
        self._table: np.ndarray = np.zeros((1, 6))
        self._table_of: object | None = None
        self._table_first = 0  # the random sample the table's first row is
        self._eligible_key: tuple | None = None
        self._eligible = False
        self.chunks = 0  # chunks flown, and the ticks in them (for the bench and the tests)
        self.ticks = 0

    def eligible(self, sim) -> bool:
        """Whether the next ticks of ``sim`` can be flown here as the Python path would."""
        c = sim.cascade
        key = (sim.params.version, c._observers_fresh, c._observer_config)
        if key != self._eligible_key:
            self._eligible_key = key
            self._eligible = self._check(sim)
        return self._eligible

    @staticmethod
    def _check(sim) -> bool:
        p = sim.params
        if p["SIM_MODEL"] != 0:
            return False
        if (p["SIM_RATE_HZ"], p["POS_RATE_HZ"], p["ATT_RATE_HZ"]) != sim.rates_at_boot:
            return False
        c = sim.cascade
        lim = c.limits
        if lim.comp_xy or lim.comp_z or lim.comp_att:
            config = (lim.comp_xy, lim.comp_z, lim.comp_att, c.pos_dt, c.att_dt)
            if c._observers_fresh or config != c._observer_config:
                return False  # the first tick of a reset compensator: Python starts it
        return True

    def fly(self, sim, n: int) -> None:
        """``n`` ticks of ``sim`` in one call of the kernel (``Simulation.chunkable``)."""
        self.load(sim, n, self.s)  # the row is _P's: the kernel reads it as it is
        table = self._table
        self._first[1] = table.shape[0]
        self._ns[0] = n
        _fly(self._S, self._P, table, self._first, self._ns)
        self.store(sim, n, self.s)

    def load(self, sim, n: int, row: np.ndarray) -> np.ndarray:
        """``sim`` packed into the state row ``row`` for ``n`` ticks; returns its parameter
        row (this chunk's own: copy it), whose disturbance table is ``self._table``."""
        p = self._params(sim)
        self._pack(sim, row)
        self._cover(sim, sim.tick * sim.plant.dt, (sim.tick + n) * sim.plant.dt)
        p[batch.DIST_ROW0] = self._table_first
        return p

    def store(self, sim, n: int, row: np.ndarray) -> None:
        """``sim`` as the kernel left it in ``row``, ``n`` ticks after ``load``."""
        self._unpack(sim, row)
        self.chunks += 1
        self.ticks += n

    # --- rows -------------------------------------------------------------------------------

    def _params(self, sim) -> np.ndarray:
        plant = sim.plant
        key = (sim.params.version, plant.speed_limit, id(sim.disturbance), id(plant.airframe))
        if key != self._key:
            self._key = key
            self._p = param_row(sim.params, sim.nominal, plant.airframe, sim.disturbance)
            self._p[PLANT + 8] = plant.speed_limit  # Plant.step clips to it
            self._P = self._p.reshape(1, -1)
            self._reference = None
        q = self._p
        lxy, _, lz = sim.cascade.shaper_limits
        reference = reference_values(sim.reference, lxy, lz)
        # Hovering, most chunks fly the very same values again (the same objects, which the
        # modes did not touch): the write is skipped. Values only equal are written: 0.0 and
        # -0.0 compare equal, and atan2 tells them apart.
        last = self._reference
        if last is None or not all(map(operator.is_, reference, last)):
            put_reference_values(q, reference)
            self._reference = reference
        q[ARMED] = 1.0 if sim.armed else 0.0
        return q

    def _cover(self, sim, t_start: float, t_end: float) -> np.ndarray:
        """The random disturbance's samples from simulated time ``t_start`` to ``t_end`` [s]:
        whole blocks of ``Disturbance``'s draw around them, redrawn only when the chunk
        leaves them, so the table stays a few hundred rows however long the flight."""
        d = sim.disturbance
        cfg = d.config
        if cfg.kind != "random" or not any(d.peak):
            self._table_first = 0
            return self._table
        first = max(math.floor((t_start - cfg.t0) * cfg.rate_hz + 1e-9), 0)
        last = max(math.floor((t_end - cfg.t0) * cfg.rate_hz + 1e-9), 0) + 1
        have = self._table_first, self._table_first + self._table.shape[0] - 1
        if self._table_of is not d or first < have[0] or last > have[1]:
            block = d.BLOCK
            start = first // block * block
            self._table_of = d
            self._table = d.rows(start, (last // block + 1) * block - start)
            self._table_first = start
        return self._table

    def _pack(self, sim, out: np.ndarray) -> None:
        # One list in STATE_COLUMNS' order, written in one assignment: element by element,
        # numpy's scalar writes cost three times the kernel's 20 ticks (measured).
        c, plant = sim.cascade, sim.plant
        w_max = plant.speed_limit
        command = sim._omega
        row = [*plant.state]
        row += [0.0 if w < 0.0 else w_max if w > w_max else w for w in command]  # Plant.step
        for sh in c.shapers:
            row += (sh.r, sh.v, sh.a, sh._r_s, sh._v_s)
        tg = c.target
        row += (tg.phi_r, tg.theta_r, tg.psi_r, tg.phid_r, tg.thetad_r, tg.u_z, tg.psid_r)
        row += (0.0, 0.0) if c._t_pos is None else (c._t_pos, 1.0)
        row.append(sim.tick)
        observers = c._observers
        for name in CHANNELS:
            o = observers.get(name)
            row += (0.0, 0.0, 0.0) if o is None else (o.v, *o.x)
        row += c._u_then
        row += c._applied
        row += (0.0, 0.0) if c._psi_r is None else (c._psi_r, 1.0)
        row += command
        row += c.u
        row.append(plant.last_impact_speed)
        out[:] = row

    def _unpack(self, sim, s: np.ndarray) -> None:
        c, plant = sim.cascade, sim.plant
        row = s.tolist()
        state = tuple(row[X : X + 12])
        plant.state = state
        command = tuple(row[COMMAND : COMMAND + 4])
        sim._omega = command
        plant._command = command
        plant._limit_used = plant.speed_limit
        omega = tuple(row[OMEGA : OMEGA + 4])
        if omega != plant.omega:
            plant.omega = omega
            plant._inputs = rotor_inputs(omega, plant.airframe)
        plant.last_impact_speed = row[IMPACT]
        for j, sh in enumerate(c.shapers):
            b = SHAPER + 5 * j
            sh.r, sh.v, sh.a, sh._r_s, sh._v_s = row[b : b + 5]
        c.target = AttitudeTarget(*row[TARGET : TARGET + 7])
        c._t_pos = row[T_POS] if row[HAS_T_POS] else None
        c._psi_r = row[PSI_R] if row[HAS_PSI_R] else None
        lim = c.limits
        if lim.comp_xy or lim.comp_z or lim.comp_att:
            q_hat = list(c.q_hat)
            for j, name in enumerate(CHANNELS):
                o = c._observers.get(name)
                if o is not None:
                    o.v, o.x = row[OBS + 3 * j], (row[OBS + 3 * j + 1], row[OBS + 3 * j + 2])
                    q_hat[j] = o.f * o.f * o.x[0]  # what its last update returned
            if not lim.comp_xy:
                q_hat[0] = q_hat[1] = 0.0
            if not lim.comp_z:
                q_hat[2] = 0.0
            c.q_hat = tuple(q_hat)
            c._u_then = tuple(row[U_THEN : U_THEN + 3])
            c._applied = tuple(row[APPLIED : APPLIED + 4])
        c.u = tuple(row[U : U + 4])
        c._last_state = state
        sim.tick = int(row[TICK])


class ChunkBatch:
    """The chunks of many vehicles flown in one call of the kernel: a fleet's
    (``mavlink_io/fleet.py``). Each vehicle's row is packed and unpacked by its own ``Chunk``
    exactly as when it flies alone, and the kernel flies each row as it flies one, so a
    vehicle's trajectory does not depend on the others'; only the calls are shared. Its
    buffers grow to the largest batch and are reused."""

    def __init__(self) -> None:
        self._S = np.zeros((0, N_STATE))
        self._P = np.zeros((0, batch.N_PARAM))
        self._ns = np.zeros(0, dtype=np.int64)
        self._first = np.zeros(1, dtype=np.int64)
        self._tables: list[np.ndarray] = []  # the tables D was made of, by identity
        self._D = np.zeros((1, 6))
        self.calls = 0  # kernel calls made, and the rows they flew (for the bench and tests)
        self.rows = 0

    def fly(self, flights: list[tuple[object, int]], failed) -> list[bool]:
        """Fly each ``(sim, n)``: ``n`` ticks of ``sim``, for which ``sim.chunkable(n)``.
        Returns which were flown. A row that raises as it is packed or unpacked is not (or no
        longer) that vehicle's truth: ``failed(j, exc)`` is told, and the others fly on."""
        k = len(flights)
        if k > self._S.shape[0]:
            size = max(k, 2 * self._S.shape[0])
            self._S = np.zeros((size, N_STATE))
            self._P = np.zeros((size, batch.N_PARAM))
            self._ns = np.zeros(size, dtype=np.int64)
            self._first = np.zeros(size + 1, dtype=np.int64)
            self._tables = []  # the marks in _first are gone with it
        S, P, ns = self._S, self._P, self._ns
        tables = []
        flown = [True] * k
        for j, (sim, n) in enumerate(flights):
            chunk = sim._chunk
            try:
                P[j] = chunk.load(sim, n, S[j])
                ns[j] = n
                tables.append(chunk._table)
            except Exception as exc:
                failed(j, exc)
                flown[j] = False
                ns[j] = 0  # flies no tick, with an empty table
                tables.append(self._D[:0])
        D = self._table_rows(tables)
        self._first[k] = D.shape[0]  # the rows past k are not flown: only k is read
        _fly(S[:k], P[:k], D, self._first, ns[:k])
        for j, (sim, n) in enumerate(flights):
            if not flown[j]:
                continue
            try:
                sim._chunk.store(sim, n, S[j])
            except Exception as exc:
                failed(j, exc)
                flown[j] = False
        self.calls += 1
        self.rows += k
        return flown

    def _table_rows(self, tables: list[np.ndarray]) -> np.ndarray:
        """The disturbance tables one after the other, ``_first`` marking where each starts;
        joined again only when one of them is a new table (a random disturbance's blocks
        change every few seconds; the others' share one empty table)."""
        same = len(tables) == len(self._tables) and all(
            a is b for a, b in zip(tables, self._tables, strict=True)
        )
        if not same:
            first = self._first
            at = 0
            for j, table in enumerate(tables):
                first[j] = at
                at += table.shape[0]
            # C order whatever the tables' own: another layout would compile the kernel again
            self._D = np.ascontiguousarray(np.concatenate(tables))
            self._tables = tables
        return self._D
