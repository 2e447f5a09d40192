"""The campaign file of ``quad-sitl sweep``: scenario, fixed parameters, distributions, report.

    [scenario]
    kind = "step"         # "step" (default) or "recover", below
    axis = "x"            # x, y or z: a position step from hover at 10 m
    step = 1.0            # m
    duration = 10.0       # s of flight per sample
    samples = 10000
    seed = 1              # every draw follows from it
    chunk = 1000          # vehicles per task (optional)

    [params]              # fixed for every flight, names from `quad-sitl params`
    DIST_KIND = 3

    [sample]              # one distribution per parameter, or per comma-joined group
    SIM_MASS_SCALE = { uniform = [0.8, 1.6] }
    "SIM_IXX_SCALE,SIM_IYY_SCALE,SIM_IZZ_SCALE" = { uniform = [0.8, 1.2] }   # one draw for all
    "COMP_XY,COMP_Z" = { choice = [0, 1] }
    POS_X_KP = { grid = [5.0, 25.0, 9] }

    [report]              # optional
    by = "SIM_MASS_SCALE" # divergence rate per bin of this input...
    bins = 8
    split = "COMP_Z"      # ...and per value of this one
    map = ["POS_X_KP", "POS_X_KD"]
    metric = "steady_rms_error"

A ``recover`` campaign flies, instead of a step, a recovery (docs/recovery.md): the vehicle at 10 m
moving at ``speed`` [m/s] toward ``course`` [rad from north, NWU], tilted by ``tilt`` [rad]
toward it, facing ``heading_error`` [rad] off north, when it is told to hold where it is facing
north (the shaper starts from its motion, as every entry into position control does). Those
four are the scenario's inputs, sampled or set in [params] like parameters (default 0), and
its metrics are ``RECOVERY_METRICS``. It takes no ``axis`` or ``step``.

Distributions: ``uniform = [lo, hi]``, ``loguniform = [lo, hi]``, ``normal = [mean, sd]``,
``integers = [lo, hi]`` (hi excluded), ``choice = [v, ...]``, ``grid = [lo, hi, n]``.

*Reproducibility.* Each distribution draws from its own stream, seeded by the campaign seed,
the distribution's key and the block of 4096 samples, and sample i takes the i-th draw. So a
sample's inputs do not depend on the chunk size, the number of workers, the order of the
file's entries, or the number of samples: a campaign of 1000 starts with the 100 flights of a
campaign of 100. Grid entries are not random: their cartesian product is cycled by sample
index.

Every drawn value is checked against the parameter table before anything flies.
"""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
import zlib
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from quad_sitl.autopilot.metrics import METRIC_NAMES
from quad_sitl.autopilot.params import INT_ENCODABLE, SPECS, ParameterError, ParameterSet
from quad_sitl.sitl.errors import InputError

AXES = ("x", "y", "z")
SCENARIOS = ("step", "recover")
# The recover scenario's own inputs: (lo, hi) of each, SI units (m/s, rad).
RECOVERY_INPUTS = {
    "speed": (0.0, 50.0),
    "course": (-2 * math.pi, 2 * math.pi),
    "heading_error": (-2 * math.pi, 2 * math.pi),
    "tilt": (0.0, 1.4),
}
RECOVERY_METRICS = (
    "converge_time_s",
    "settle_time_s",
    "bound_s",
    "converged",
    "settled",
    "within_bound",
    "max_error_m",
)
KINDS = {"uniform": 2, "loguniform": 2, "normal": 2, "integers": 2, "choice": None, "grid": 3}
METRICS = METRIC_NAMES
MAX_SAMPLES = 100_000_000
BLOCK = 4096  # samples per seeded block of a distribution's stream
# Parameters whose valid values depend on others (params.check_consistency): every sample's
# combination is checked when one of them is sampled.
COUPLED = {"SIM_RATE_HZ", "ATT_RATE_HZ", "POS_RATE_HZ", "MIX_THR_MIN", "MIX_THR_MAX"}


class ConfigError(InputError):
    """A campaign file that cannot be flown, with the reason."""


@dataclass(frozen=True)
class Distribution:
    names: tuple[str, ...]  # parameters that share each draw
    kind: str
    args: tuple[float, ...]

    @property
    def key(self) -> str:
        return ",".join(self.names)

    def draw(self, seed: int, start: int, stop: int) -> np.ndarray:
        """Draws ``start`` to ``stop`` of this distribution's stream. The stream is cut into
        blocks of ``BLOCK`` samples, each seeded by (seed, key, block), so any slice costs
        its own length, not its offset."""
        first, last = start // BLOCK, (stop - 1) // BLOCK
        parts = [self._block(seed, b) for b in range(first, last + 1)]
        values = np.concatenate(parts) if parts else np.empty(0)
        return values[start - first * BLOCK : stop - first * BLOCK]

    def _block(self, seed: int, block: int) -> np.ndarray:
        rng = np.random.default_rng([seed, zlib.crc32(self.key.encode()), block])
        n = BLOCK
        a = self.args
        if self.kind == "uniform":
            return rng.uniform(a[0], a[1], n)
        if self.kind == "loguniform":
            return np.exp(rng.uniform(math.log(a[0]), math.log(a[1]), n))
        if self.kind == "normal":
            return rng.normal(a[0], a[1], n)
        if self.kind == "integers":
            return rng.integers(int(a[0]), int(a[1]), n).astype(float)
        if self.kind == "choice":
            return np.asarray(a, dtype=float)[rng.integers(0, len(a), n)]
        raise AssertionError(self.kind)  # grids are expanded by SweepConfig.inputs


@dataclass(frozen=True)
class Report:
    by: str | None = None
    bins: int = 8
    split: str | None = None
    map: tuple[str, str] | None = None
    metric: str = "steady_rms_error"


@dataclass(frozen=True)
class SweepConfig:
    axis: str
    step: float  # m
    duration: float  # s
    samples: int
    seed: int
    chunk: int
    fixed: dict[str, float]
    distributions: tuple[Distribution, ...]
    report: Report = field(default_factory=Report)
    kind: str = "step"  # one of SCENARIOS

    @property
    def metrics(self) -> tuple[str, ...]:
        """The columns each flight is scored in."""
        return RECOVERY_METRICS if self.kind == "recover" else METRICS

    @property
    def input_names(self) -> tuple[str, ...]:
        names = [n for d in self.distributions for n in d.names]
        random_kind = self.fixed.get("DIST_KIND", 0) == 3 or "DIST_KIND" in names
        if random_kind and "DIST_SEED" not in names and "DIST_SEED" not in self.fixed:
            names.append("DIST_SEED")  # else every random flight would share one sequence
        return tuple(names)

    def inputs(self, start: int = 0, stop: int | None = None) -> dict[str, np.ndarray]:
        """The sampled inputs of samples [start, stop), by parameter name."""
        stop = self.samples if stop is None else stop
        out: dict[str, np.ndarray] = {}
        grids = [d for d in self.distributions if d.kind == "grid"]
        sizes = [int(d.args[2]) for d in grids]
        index = np.arange(start, stop)
        for d in self.distributions:
            if d.kind == "grid":
                continue
            values = d.draw(self.seed, start, stop)
            for name in d.names:
                out[name] = values
        # Cartesian product of the grids, the last one fastest, cycled by sample index.
        stride = 1
        for d, size in reversed(list(zip(grids, sizes, strict=True))):
            points = np.linspace(d.args[0], d.args[1], size)
            values = points[(index // stride) % size]
            stride *= size
            for name in d.names:
                out[name] = values
        if "DIST_SEED" not in out and "DIST_SEED" in self.input_names:
            # The random disturbance needs a seed per flight, else all share one sequence.
            seeds = Distribution(("DIST_SEED",), "integers", (0, INT_ENCODABLE))
            out["DIST_SEED"] = seeds.draw(self.seed, start, stop)
        for name, spec in SPECS.items():
            if name in out and spec.kind is int:
                out[name] = np.round(out[name])
        return out

    def parameters(self) -> dict[str, float]:
        """The fixed values that are parameters (not the recover scenario's inputs)."""
        return {k: v for k, v in self.fixed.items() if k in SPECS}

    def digest(self) -> str:
        """What a resumed sweep must match."""
        blob = json.dumps(
            {
                "kind": self.kind,
                "axis": self.axis,
                "step": self.step,
                "duration": self.duration,
                "samples": self.samples,
                "seed": self.seed,
                "chunk": self.chunk,
                "fixed": self.fixed,
                "dist": [(d.names, d.kind, d.args) for d in self.distributions],
            },
            sort_keys=True,
        )
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def chunks(self) -> list[tuple[int, int]]:
        return [(a, min(a + self.chunk, self.samples)) for a in range(0, self.samples, self.chunk)]


def load(path: str | Path) -> SweepConfig:
    """Read and check a campaign file; raises ConfigError naming what is wrong."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise ConfigError(f"{path}: not valid TOML: {e}") from None
    try:
        return parse(doc)
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from None


def parse(doc: dict) -> SweepConfig:
    unknown = set(doc) - {"scenario", "params", "sample", "report"}
    if unknown:
        raise ConfigError(f"unknown section(s) {', '.join(sorted(unknown))}")
    sc = dict(doc.get("scenario", {}))
    allowed = {"kind", "axis", "step", "duration", "samples", "seed", "chunk"}
    if set(sc) - allowed:
        raise ConfigError(f"unknown [scenario] key(s) {', '.join(sorted(set(sc) - allowed))}")
    kind = sc.get("kind", "step")
    if kind not in SCENARIOS:
        raise ConfigError(f"[scenario] kind must be one of {', '.join(SCENARIOS)}, got {kind!r}")
    if kind == "recover" and {"axis", "step"} & set(sc):
        raise ConfigError("[scenario] a recover campaign takes no axis or step")
    axis = sc.get("axis", "x")
    if axis not in AXES:
        raise ConfigError(f"[scenario] axis must be one of {', '.join(AXES)}, got {axis!r}")
    step = _number(sc.get("step", 1.0), "[scenario] step")
    if step == 0 or abs(step) > 50:
        raise ConfigError("[scenario] step must be non-zero and at most 50 m")
    duration = _number(sc.get("duration", 10.0), "[scenario] duration")
    if not 0.5 <= duration <= 600:
        raise ConfigError("[scenario] duration must be in [0.5, 600] s")
    samples = _integer(sc.get("samples", 1000), "[scenario] samples")
    if not 1 <= samples <= MAX_SAMPLES:
        raise ConfigError(f"[scenario] samples must be in [1, {MAX_SAMPLES}]")
    seed = _integer(sc.get("seed", 0), "[scenario] seed")
    if seed < 0:
        raise ConfigError("[scenario] seed must be non-negative")
    chunk = _integer(sc.get("chunk", 1000), "[scenario] chunk")
    if not 1 <= chunk <= 100_000:
        raise ConfigError("[scenario] chunk must be in [1, 100000]")

    fixed = {}
    for name, value in doc.get("params", {}).items():
        _known(name, "[params]", kind)
        fixed[name] = _number(value, f"[params] {name}")
    for name, value in fixed.items():
        lo, hi = _range(name)
        if name in RECOVERY_INPUTS and not lo <= value <= hi:
            raise ConfigError(f"[params] {name} = {value:g} is outside [{lo:g}, {hi:g}]")
    try:
        ParameterSet({k: v for k, v in fixed.items() if k in SPECS})
    except ParameterError as e:
        raise ConfigError(f"[params]: {e}") from None

    dists = []
    seen: set[str] = set()
    for key, spec in doc.get("sample", {}).items():
        names = tuple(n.strip() for n in key.split(","))
        for n in names:
            _known(n, "[sample]", kind)
            if n == "SIM_RATE_HZ":
                raise ConfigError(
                    "SIM_RATE_HZ cannot be sampled: a batch shares one clock; set it in [params]"
                )
            if n in seen or n in fixed:
                raise ConfigError(f"{n} is given twice (in [params] or [sample])")
            seen.add(n)
        dists.append(_distribution(names, spec))

    rep = dict(doc.get("report", {}))
    if set(rep) - {"by", "bins", "split", "map", "metric"}:
        extra = set(rep) - {"by", "bins", "split", "map", "metric"}
        raise ConfigError(f"unknown [report] key(s) {', '.join(sorted(extra))}")
    sampled = {n for d in dists for n in d.names}
    for k in ("by", "split"):
        if k in rep and rep[k] not in sampled:
            raise ConfigError(f"[report] {k} = {rep[k]!r} is not a sampled input")
    if "map" in rep:
        m = rep["map"]
        if not (isinstance(m, list) and len(m) == 2 and all(n in sampled for n in m)):
            raise ConfigError("[report] map must name two sampled inputs")
        rep["map"] = tuple(m)
    metrics = RECOVERY_METRICS if kind == "recover" else METRICS
    rep.setdefault("metric", metrics[0] if kind == "recover" else "steady_rms_error")
    if rep["metric"] not in metrics:
        raise ConfigError(f"[report] metric must be one of {', '.join(metrics)}")
    bins = _integer(rep.get("bins", 8), "[report] bins")
    if not 1 <= bins <= 100:
        raise ConfigError("[report] bins must be in [1, 100]")
    rep["bins"] = bins

    report = Report(**rep)
    config = SweepConfig(
        axis, step, duration, samples, seed, chunk, fixed, tuple(dists), report, kind
    )
    _check_ranges(config)
    return config


def with_samples(config: SweepConfig, samples: int) -> SweepConfig:
    """The same campaign with another number of samples (the first ones are unchanged)."""
    if not 1 <= samples <= MAX_SAMPLES:
        raise ConfigError(f"samples must be in [1, {MAX_SAMPLES}], got {samples}")
    config = replace(config, samples=samples)
    _check_ranges(config)
    return config


def _distribution(names: tuple[str, ...], spec) -> Distribution:
    where = f"[sample] {','.join(names)}"
    if not isinstance(spec, dict) or len(spec) != 1:
        raise ConfigError(f"{where} must be one of {{ {' | '.join(KINDS)} = [...] }}")
    ((kind, args),) = spec.items()
    if kind not in KINDS:
        raise ConfigError(f"{where}: unknown distribution {kind!r} ({', '.join(KINDS)})")
    if not isinstance(args, list) or not args:
        raise ConfigError(f"{where}: {kind} takes a list of numbers")
    args = tuple(_number(a, where) for a in args)
    n = KINDS[kind]
    if n is not None and len(args) != n:
        raise ConfigError(f"{where}: {kind} takes {n} numbers, got {len(args)}")
    if kind in ("uniform", "loguniform", "integers") and not args[0] < args[1]:
        raise ConfigError(f"{where}: {kind} needs lo < hi")
    if kind == "loguniform" and args[0] <= 0:
        raise ConfigError(f"{where}: loguniform needs lo > 0")
    if kind == "normal" and args[1] < 0:
        raise ConfigError(f"{where}: normal needs sd >= 0")
    if kind == "grid" and (args[2] != int(args[2]) or not 1 <= args[2] <= 10_000):
        raise ConfigError(f"{where}: grid = [lo, hi, n] needs a whole n in [1, 10000]")
    return Distribution(names, kind, args)


def _check_ranges(config: SweepConfig) -> None:
    """Every drawn value inside its parameter's range, and the combinations valid."""
    for a, b in config.chunks():
        inputs = config.inputs(a, b)
        for name, values in inputs.items():
            lo, hi = _range(name)
            outside = (values < lo) | (values > hi)
            bad = np.nonzero(outside | ~np.isfinite(values))[0]
            if len(bad):
                i = int(bad[0])
                raise ConfigError(
                    f"sample {a + i} draws {name} = {values[i]:g}, outside its range "
                    f"[{lo:g}, {hi:g}] ({len(bad)} such draws in samples "
                    f"{a}..{b - 1}); narrow the distribution"
                )
        params = {n: v for n, v in inputs.items() if n in SPECS}
        coupled = bool(COUPLED & set(params))
        for i in range(b - a if coupled else 1):
            try:
                ParameterSet({**config.parameters(), **{n: float(v[i]) for n, v in params.items()}})
            except ParameterError as e:
                raise ConfigError(f"sample {a + i}: {e}") from None


def _known(name: str, where: str, kind: str = "step") -> None:
    if name in RECOVERY_INPUTS and kind == "recover":
        return
    if name in RECOVERY_INPUTS:
        raise ConfigError(f"{where}: {name!r} is an input of a recover campaign only")
    if name not in SPECS:
        raise ConfigError(f"{where}: unknown parameter {name!r} (see `quad-sitl params`)")


def _range(name: str) -> tuple[float, float]:
    if name in RECOVERY_INPUTS:
        return RECOVERY_INPUTS[name]
    return SPECS[name].minimum, SPECS[name].maximum


def _number(v, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ConfigError(f"{where} must be a finite number, got {v!r}")
    return float(v)


def _integer(v, where: str) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise ConfigError(f"{where} must be a whole number, got {v!r}")
    return v
