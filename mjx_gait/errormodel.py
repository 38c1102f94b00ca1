"""Error models as data: the uncertain factors of a real robot and its floor (docs/real-robot.md).

An error model is a list of named *factors*; each has a distribution (``normal``: mean, sigma;
``uniform``: low, high), a unit, a size (1, or 10 for a per-servo factor in the servo order of
``mjx_gait.gait.SERVOS``), the side it acts on (``model``: a MuJoCo model field; ``control``:
the servo targets) and a *nominal* value (the error-free robot: offset 0, factor 1, latency 0;
the mean for the floor).  Flattened, a model is a vector of D columns, ``offset[r_hip_roll]``
style, each column in its factor's group.

A model is a small TOML (or JSON) file, one table per factor::

    name = "mine"
    [friction]
    distribution = "normal"
    mean = 0.1
    sigma = 0.01
    [offset]                     # per servo, degrees; a list gives one value per servo
    distribution = "normal"
    mean = 0.0
    sigma = [0.5, 0.5, 0.3, 0.5, 0.5, 0.5, 0.5, 0.3, 0.5, 0.5]

Presets (``PRESETS``): ``paper`` (the floor of the paper, as today's pipeline) and ``hobby``
(the floor plus servo, torso and latency errors); each number's source is in its file.

Sampling (``ErrorModel.sample``): a scrambled Sobol sequence in all D dimensions
(``scipy.stats.qmc``, seeded by ``seed``: the same seed gives the same points, and the first m
of n points are the m points) through each column's inverse CDF.  For the ``paper`` model this
is, point for point, ``uncertainty.qmc_floors`` of today's pipeline.  A *scale* s multiplies
every column's deviation from its nominal, x_s = nominal + s (x − nominal), on the same
underlying draws: σ × s exactly, |x_s − nominal| monotone in s (the tolerance search of
``mjx_gait.gsa`` relies on this), s = 0 the nominal robot.  Values are then clipped to the
factor's valid range (``clip``; at the presets' spread no draw reaches one: each normal's bound
is at least 9.9 σ away).

Engines: ``parameters`` gives every column as a ``params.Parameter`` of both engines: the
model-side ones (floor, per-servo stiffness and torque, torso mass) set model fields, the
control-side ones (per-servo offset, latency) the servo targets.  ``split`` gives each
factor's (N, size) block.  Imports numpy, and scipy when sampling.
"""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mjx_gait.gait import SERVOS

PRESET_DIR = Path(__file__).resolve().parent / "errormodels"
DISTRIBUTIONS = {"normal": ("mean", "sigma"), "uniform": ("low", "high")}
SIDES = ("model", "control")
SUFFIXES = (".toml", ".json")
MAX_CLIPPED = 1e-3  #: a factor may put at most this probability outside its valid range
_U_EPS = 1e-12  # the uniform draws are clipped to [eps, 1 − eps] before an inverse CDF
_INF = math.inf


@dataclass(frozen=True)
class Kind:
    """What the package knows of a factor name: unit, size, side, nominal (None: the mean),
    valid range, meaning."""

    unit: str
    size: int
    side: str
    nominal: float | None
    clip: tuple[float, float]
    meaning: str


#: The factors the engines will implement (issue 25); a file may name no others.
KNOWN = {
    "friction": Kind("1", 1, "model", None, (1e-4, _INF), "floor sliding friction μ_1"),
    "restitution": Kind("1", 1, "model", None, (1e-4, 1 - 1e-4), "floor restitution μ_2"),
    "offset": Kind("deg", 10, "control", 0.0, (-_INF, _INF),
                   "servo centring offset, added to every target of that servo"),
    "stiffness": Kind("1", 10, "model", 1.0, (0.01, _INF), "factor on the servo's kp"),
    "torque": Kind("1", 10, "model", 1.0, (0.01, _INF), "factor on the servo's torque limit"),
    "torso_mass": Kind("1", 1, "model", 1.0, (0.01, _INF), "factor on the torso's mass"),
    "latency": Kind("ms", 1, "control", 0.0, (0.0, _INF), "the schedule played late by"),
}  # fmt: skip
_META = ("name", "description", "version")
_FACTOR_KEYS = {"distribution", "unit", "size", "side", "nominal", "clip", "source"}


def _sample_count(n) -> int:
    if int(n) != n or n < 1:
        raise ValueError(f"samples must be a whole number >= 1, got {n}")
    return int(n)


def _fail(where: str, msg: str):
    raise ValueError(f"{where}: {msg}")


@dataclass(frozen=True)
class Factor:
    """One named factor: ``params`` holds the distribution's two parameters, one value per
    column (``mean``/``sigma`` or ``low``/``high``), ``nominal`` one value per column."""

    name: str
    distribution: str
    params: dict
    unit: str = "1"
    size: int = 1
    side: str = "model"
    nominal: tuple = ()
    clip: tuple = (-_INF, _INF)
    source: str = ""

    @property
    def columns(self) -> tuple[str, ...]:
        if self.size == 1:
            return (self.name,)
        labels = SERVOS if self.size == len(SERVOS) else [str(i) for i in range(self.size)]
        return tuple(f"{self.name}[{s}]" for s in labels)

    def mean(self) -> np.ndarray:
        p = self.params
        if self.distribution == "normal":
            return np.asarray(p["mean"], float)
        return (np.asarray(p["low"], float) + np.asarray(p["high"], float)) / 2

    def std(self) -> np.ndarray:
        p = self.params
        if self.distribution == "normal":
            return np.asarray(p["sigma"], float)
        return (np.asarray(p["high"], float) - np.asarray(p["low"], float)) / math.sqrt(12)

    def quantile(self, u: np.ndarray) -> np.ndarray:
        """Inverse CDF at ``u`` (n, size), unclipped."""
        p = self.params
        if self.distribution == "normal":
            from scipy.stats import norm

            return np.asarray(p["mean"]) + np.asarray(p["sigma"]) * norm.ppf(u)
        lo, hi = np.asarray(p["low"]), np.asarray(p["high"])
        return lo + u * (hi - lo)

    def scaled(self, s: float) -> Factor:
        """The factor with every deviation from the nominal × s (σ × s)."""
        nom = np.asarray(self.nominal, float)
        if self.distribution == "normal":
            mean = nom + s * (np.asarray(self.params["mean"]) - nom)
            new = {"mean": mean, "sigma": s * np.asarray(self.params["sigma"])}
        else:
            new = {k: nom + s * (np.asarray(self.params[k]) - nom) for k in ("low", "high")}
        params = {k: tuple(float(x) for x in v) for k, v in new.items()}
        return Factor(self.name, self.distribution, params, self.unit, self.size, self.side,
                      self.nominal, self.clip, self.source)  # fmt: skip

    def to_dict(self) -> dict:
        d = {"distribution": self.distribution}
        for k, v in self.params.items():
            d[k] = v[0] if len(set(v)) == 1 else list(v)
        nominal = self.nominal[0] if len(set(self.nominal)) == 1 else list(self.nominal)
        d |= {"unit": self.unit, "size": self.size, "side": self.side, "nominal": nominal}
        d["clip"] = [None if math.isinf(c) else c for c in self.clip]
        if self.source:
            d["source"] = self.source
        return d


def _numbers(where: str, key: str, value, size: int) -> tuple:
    vals = value if isinstance(value, list | tuple) else [value]
    if len(vals) not in (1, size):
        _fail(where, f"{key} has {len(vals)} values, the factor has size {size} (give 1 or {size})")
    if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in vals):
        _fail(where, f"{key} must be a number or a list of numbers, got {value!r}")
    if not all(math.isfinite(v) for v in vals):
        _fail(where, f"{key} must be finite, got {value!r}")
    return tuple(float(v) for v in vals) * (size if len(vals) == 1 else 1)


def _mass_outside(dist: str, params: dict, lo: float, hi: float) -> float:
    """Largest probability, over the columns, of a draw outside [lo, hi] (at scale 1)."""
    if dist == "normal":
        from scipy.stats import norm

        mean, sigma = np.asarray(params["mean"]), np.asarray(params["sigma"])
        with np.errstate(divide="ignore", invalid="ignore"):
            p = norm.cdf((lo - mean) / sigma) + norm.sf((hi - mean) / sigma)
        p = np.where(sigma > 0, p, ((mean < lo) | (mean > hi)).astype(float))
        return float(np.max(p))
    a, b = np.asarray(params["low"]), np.asarray(params["high"])
    width = b - a
    cut = np.clip(lo - a, 0, width) + np.clip(b - hi, 0, width)
    with np.errstate(divide="ignore", invalid="ignore"):
        p = np.where(width > 0, cut / width, ((a < lo) | (a > hi)).astype(float))
    return float(np.max(p))


def make_factor(name: str, spec: dict, *, strict: bool = True, where: str = "") -> Factor:
    """A checked ``Factor`` from one factor table of a file.  ``strict``: ``name`` must be one
    of ``KNOWN`` (its unit, size and side are then fixed); otherwise unit, size, side default
    to "1", 1, "model"."""
    where = f"{where}factor '{name}'"
    if not isinstance(spec, dict):
        _fail(where, f"must be a table of keys, got {spec!r}")
    kind = KNOWN.get(name)
    if strict and kind is None:
        _fail(where, f"unknown factor; known: {', '.join(KNOWN)}")
    dist = spec.get("distribution")
    if dist not in DISTRIBUTIONS:
        _fail(where, f"unknown distribution {dist!r}; known: {', '.join(DISTRIBUTIONS)}")
    names = DISTRIBUTIONS[dist]
    extra = set(spec) - _FACTOR_KEYS - set(names)
    if extra:
        _fail(where, f"unknown key(s) {', '.join(sorted(extra))} for a {dist} factor "
                     f"(keys: {', '.join(names)}, {', '.join(sorted(_FACTOR_KEYS))})")  # fmt: skip
    missing = [k for k in names if k not in spec]
    if missing:
        _fail(where, f"a {dist} factor needs {' and '.join(names)}; missing {', '.join(missing)}")
    size = spec.get("size", kind.size if kind else 1)
    unit = spec.get("unit", kind.unit if kind else "1")
    side = spec.get("side", kind.side if kind else "model")
    if not isinstance(size, int) or isinstance(size, bool) or size < 1:
        _fail(where, f"size must be a whole number >= 1, got {size!r}")
    for key, given, fixed in (("size", size, "size"), ("unit", unit, "unit"),
                              ("side", side, "side")):  # fmt: skip
        if kind is not None and given != getattr(kind, fixed):
            _fail(where, f"{key} is {getattr(kind, fixed)!r} for this factor, got {given!r}")
    if side not in SIDES:
        _fail(where, f"side must be one of {', '.join(SIDES)}, got {side!r}")
    params = {k: _numbers(where, k, spec[k], size) for k in names}
    if dist == "normal" and min(params["sigma"]) < 0:
        _fail(where, f"sigma must be >= 0, got {spec['sigma']!r}")
    if dist == "uniform" and any(
        lo > hi for lo, hi in zip(params["low"], params["high"], strict=True)
    ):
        _fail(where, f"uniform needs low <= high, got low {spec['low']!r}, high {spec['high']!r}")
    clip = spec.get("clip", kind.clip if kind else (-_INF, _INF))
    if not isinstance(clip, list | tuple) or len(clip) != 2:
        _fail(where, f"clip must be [low, high] (null: unbounded), got {clip!r}")
    clip = (-_INF if clip[0] is None else clip[0], _INF if clip[1] is None else clip[1])
    if not all(isinstance(c, int | float) for c in clip) or clip[0] >= clip[1]:
        _fail(where, f"clip must be two numbers low < high, got {list(clip)!r}")
    default_nominal = kind.nominal if kind is not None else None
    if "nominal" in spec:
        nominal = _numbers(where, "nominal", spec["nominal"], size)
    elif default_nominal is not None:
        nominal = (float(default_nominal),) * size
    else:
        f = Factor(name, dist, params, unit, size, side)
        nominal = tuple(float(x) for x in f.mean())
    lo, hi = float(clip[0]), float(clip[1])
    if any(not lo <= v <= hi for v in nominal):
        _fail(where, f"nominal {list(nominal)} is outside the valid range [{lo}, {hi}]")
    outside = _mass_outside(dist, params, lo, hi)
    if outside > MAX_CLIPPED:
        _fail(
            where,
            f"{outside:.1%} of its draws fall outside the valid range [{lo:g}, {hi:g}] "
            f"and would be clipped (at most {MAX_CLIPPED:.1%}); narrow the distribution",
        )
    source = spec.get("source", "")
    if not isinstance(source, str):
        _fail(where, f"source must be text, got {source!r}")
    return Factor(name, dist, params, unit, size, side, nominal, (lo, hi), source)


@dataclass(frozen=True)
class ErrorModel:
    """A flat vector of D uncertain columns made of named factors (module docstring)."""

    factors: tuple
    name: str = ""
    description: str = ""

    def __post_init__(self):
        if not self.factors:
            _fail(f"error model {self.name!r}", "has no factors")
        names = [f.name for f in self.factors]
        if len(set(names)) != len(names):
            _fail(f"error model {self.name!r}", f"a factor is named twice: {names}")
        object.__setattr__(self, "factors", tuple(self.factors))

    # -- the columns -------------------------------------------------------------------------
    @property
    def D(self) -> int:  # noqa: N802 (the issue's name for the dimension)
        return sum(f.size for f in self.factors)

    @property
    def columns(self) -> tuple[str, ...]:
        """Name of every column: ``friction``, ``offset[r_hip_roll]``, ..."""
        return tuple(c for f in self.factors for c in f.columns)

    @property
    def groups(self) -> tuple[str, ...]:
        """The factor (group) of every column."""
        return tuple(f.name for f in self.factors for _ in range(f.size))

    @property
    def factor_names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.factors)

    @property
    def units(self) -> tuple[str, ...]:
        return tuple(f.unit for f in self.factors for _ in range(f.size))

    @property
    def sides(self) -> tuple[str, ...]:
        return tuple(f.side for f in self.factors for _ in range(f.size))

    @property
    def nominal(self) -> np.ndarray:
        """(D,) the error-free values (what the engines use for a factor not varied)."""
        return np.concatenate([np.asarray(f.nominal, float) for f in self.factors])

    @property
    def mean(self) -> np.ndarray:
        """(D,) each column's mean (before clipping)."""
        return np.concatenate([f.mean() for f in self.factors])

    @property
    def std(self) -> np.ndarray:
        """(D,) each column's standard deviation (before clipping), in its unit."""
        return np.concatenate([f.std() for f in self.factors])

    def slices(self) -> dict[str, slice]:
        """Factor name → its columns' slice."""
        out, i = {}, 0
        for f in self.factors:
            out[f.name] = slice(i, i + f.size)
            i += f.size
        return out

    def varying(self) -> tuple[str, ...]:
        """The factors with a nonzero spread (a batch need vary only these fields)."""
        return tuple(f.name for f in self.factors if np.any(f.std() > 0))

    def parameters(self, m=None) -> tuple:
        """The engines' ``params.Parameter`` of every column, in column order, so that
        ``make_evaluator(params=model.parameters(m))`` takes this model's samples
        (``sample``) as env rows in both engines.  ``m``: the ``MjModel`` (default the
        bundled robot; the torso's body is looked up in it).

        Model-side factors (floor, stiffness, torque, torso mass) set model fields; the
        control-side ones (offset, latency) act on the servo targets (``Parameter.control``),
        in both engines alike.
        """
        from mjx_gait import params as P

        if m is None:
            from mjx_gait.model import load_model

            m = load_model()
        make = {"friction": lambda i: P.FRICTION, "restitution": lambda i: P.RESTITUTION,
                "stiffness": P.servo_stiffness, "torque": P.servo_torque,
                "torso_mass": lambda i: P.torso_mass_factor(m),
                "offset": P.servo_offset, "latency": lambda i: P.LATENCY}  # fmt: skip
        out = []
        for f in self.factors:
            if f.name not in make:
                _fail(f"error model {self.name!r}", f"factor {f.name!r} has no engine setter")
            out.extend(make[f.name](i) for i in range(f.size))
        return tuple(out)

    def factor(self, name: str) -> Factor:
        for f in self.factors:
            if f.name == name:
                return f
        _fail(f"error model {self.name!r}", f"no factor {name!r}; it has {self.factor_names}")

    def split(self, X) -> dict[str, np.ndarray]:
        """Factor name → its block of ``X`` (N, D): (N,) for a size-1 factor, (N, size)
        otherwise."""
        X = self._check_x(X)
        return {f.name: (X[:, s] if f.size > 1 else X[:, s.start])
                for f, s in zip(self.factors, self.slices().values(), strict=True)}  # fmt: skip

    # -- scaling -----------------------------------------------------------------------------
    def scale_vector(self, scale=1.0, default: float = 1.0) -> np.ndarray:
        """(D,) per-column scale from a number, a (D,) array, or a mapping group → scale
        (groups not named get ``default``)."""
        if isinstance(scale, dict):
            unknown = set(scale) - set(self.factor_names)
            if unknown:
                _fail(
                    f"error model {self.name!r}",
                    f"unknown group(s) {sorted(unknown)}; groups: {self.factor_names}",
                )
            s = np.array([float(scale.get(g, default)) for g in self.groups])
        else:
            s = np.broadcast_to(np.asarray(scale, float), (self.D,)).copy()
        if np.any(~np.isfinite(s)) or np.any(s < 0):
            _fail(f"error model {self.name!r}", f"scales must be finite and >= 0, got {scale!r}")
        return s

    def scaled(self, scale, default: float = 1.0) -> ErrorModel:
        """The model with σ × s for the groups named in ``scale`` (a mapping group → s, or one
        number for all); deviations from the nominal × s, so ``scaled(m).sample(n, seed)`` is
        ``sample(n, seed, scale=m)``: the same underlying draws."""
        if not isinstance(scale, dict):
            scale = {g: float(scale) for g in self.factor_names}
        self.scale_vector(scale, default)  # checks
        factors = tuple(f.scaled(float(scale.get(f.name, default))) for f in self.factors)
        return ErrorModel(factors, self.name, self.description)

    def only(self, *groups: str) -> ErrorModel:
        """The model with every group not named held at its nominal (σ × 0), on the same D
        columns and draws: ``hobby.only("offset")`` is "the servo offsets alone"."""
        for g in groups:
            self.factor(g)  # checks the name
        return self.scaled({g: 0.0 for g in self.factor_names if g not in groups})

    def widened(self, factor: float = 1.5) -> ErrorModel:
        """Every σ × ``factor`` (the held-out model of the validation)."""
        out = self.scaled(float(factor))
        return ErrorModel(out.factors, f"{self.name}×{factor:g}", self.description)

    # -- sampling ----------------------------------------------------------------------------
    def unit_sample(self, n: int, seed: int = 0) -> np.ndarray:
        """(n, D) scrambled Sobol points in (0, 1) (a power of two keeps their balance)."""
        from scipy.stats import qmc

        n = _sample_count(n)
        gen = qmc.Sobol(d=self.D, scramble=True, seed=np.random.default_rng(seed))
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", "The balance properties", UserWarning)
            return gen.random(int(n))

    def from_unit(self, U, scale=1.0) -> np.ndarray:
        """(N, D) values at the uniform points ``U`` (N, D): inverse CDF, then deviations
        from the nominal × ``scale`` (see ``scale_vector``), then clipped to each factor's
        valid range."""
        U = np.asarray(U, float)
        if U.ndim != 2 or U.shape[1] != self.D:
            raise ValueError(f"unit points must be (N, {self.D}), got shape {U.shape}")
        U = np.clip(U, _U_EPS, 1 - _U_EPS)
        s = self.scale_vector(scale)
        nom = self.nominal
        pairs = zip(self.factors, self.slices().values(), strict=True)
        X = np.concatenate([f.quantile(U[:, sl]) for f, sl in pairs], axis=1)
        X = nom + s * (X - nom)
        return np.clip(X, *self._clip_bounds())

    def sample(self, n: int, seed: int = 0, scale=1.0) -> np.ndarray:
        """(n, D) quasi-random samples (module docstring); same seed → same points."""
        return self.from_unit(self.unit_sample(n, seed), scale)

    def random(self, n: int, seed: int = 0, scale=1.0) -> np.ndarray:
        """(n, D) pseudo-random samples, independent rows (numpy PCG64 from ``seed``): the
        validation's fresh samples, whose feasible count is binomial (exact intervals).
        One standard normal z per entry: a normal column is mean + σ z (for ``paper``, the
        same numbers as ``uncertainty.sample_parameters``), a uniform one low + (high − low)
        Φ(z); then scaled and clipped as ``from_unit``."""
        from scipy.stats import norm

        z = np.random.default_rng(seed).standard_normal((_sample_count(n), self.D))
        parts = []
        for f, sl in zip(self.factors, self.slices().values(), strict=True):
            p = f.params
            if f.distribution == "normal":
                parts.append(np.asarray(p["mean"]) + np.asarray(p["sigma"]) * z[:, sl])
            else:
                lo, hi = np.asarray(p["low"]), np.asarray(p["high"])
                parts.append(lo + norm.cdf(z[:, sl]) * (hi - lo))
        X = np.concatenate(parts, axis=1)
        s = self.scale_vector(scale)
        if np.any(s != 1.0):
            nom = self.nominal
            X = nom + s * (X - nom)
        return np.clip(X, *self._clip_bounds())

    def _clip_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo = np.concatenate([np.full(f.size, f.clip[0]) for f in self.factors])
        hi = np.concatenate([np.full(f.size, f.clip[1]) for f in self.factors])
        return lo, hi

    def with_floor(self, mean, sigma) -> ErrorModel:
        """The model with its floor (friction, restitution) replaced by independent
        normals N(mean, σ²) (the command's ``--friction``/``--restitution``/``--sigma``),
        first in column order; the other factors as they are."""
        mean, sigma = np.asarray(mean, float), np.asarray(sigma, float)
        floor = tuple(
            make_factor(name, {"distribution": "normal", "mean": float(mean[i]),
                               "sigma": float(sigma[i]), "source": "the command's floor"},
                        where=f"error model {self.name!r}: ")
            for i, name in enumerate(("friction", "restitution"))
        )  # fmt: skip
        rest = tuple(f for f in self.factors if f.name not in ("friction", "restitution"))
        return ErrorModel(floor + rest, self.name, self.description)

    def floor(self) -> tuple[np.ndarray, np.ndarray]:
        """(mean, σ) of (friction, restitution); a model without them is refused."""
        names = self.factor_names
        if "friction" not in names or "restitution" not in names:
            _fail(f"error model {self.name!r}", "needs the floor factors friction and "
                  "restitution (the robust stage's floor)")  # fmt: skip
        fs = (self.factor("friction"), self.factor("restitution"))
        return np.array([f.mean()[0] for f in fs]), np.array([f.std()[0] for f in fs])

    def floor_alone(self) -> ErrorModel:
        """The model with only its floor varying (``only("friction", "restitution")``), named
        "NAME floor only": the paper's comparison."""
        floor = self.only(*(g for g in ("friction", "restitution") if g in self.factor_names))
        return ErrorModel(floor.factors, f"{self.name} floor only", self.description)

    def check_evaluator(self, evaluate) -> None:
        """A one-line ``ValueError`` unless ``evaluate``'s env rows are this model's columns
        (``make_evaluator(params=model.parameters())``)."""
        names = tuple(p.name for p in evaluate.params)
        if names != self.columns:
            raise ValueError(
                f"the evaluator's parameters ({len(names)}: {', '.join(names[:3])}...) are not "
                f"the columns of error model {self.name!r} ({self.D}); build it with "
                "make_evaluator(params=model.parameters())"
            )

    @property
    def floor_only(self) -> bool:
        """True when nothing but the floor varies (the paper's model)."""
        return set(self.varying()) <= {"friction", "restitution"}

    def distance(self, X) -> np.ndarray:
        """(N,) Mahalanobis distance of each sample from the mean in standardised units,
        √Σ_j ((x_j − mean_j)/σ_j)² over the columns with σ_j > 0 (independent columns);
        ``np.argsort(-d)`` orders a sample set most extreme first, for a screen."""
        X = self._check_x(X)
        std = self.std
        on = std > 0
        z = (X[:, on] - self.mean[on]) / std[on]
        return np.sqrt(np.sum(z * z, axis=1))

    def _check_x(self, X) -> np.ndarray:
        X = np.asarray(X, float)
        if X.ndim != 2 or X.shape[1] != self.D:
            raise ValueError(f"samples must be (N, {self.D}) for error model {self.name!r}, "
                             f"got shape {X.shape}")  # fmt: skip
        return X

    # -- files -------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        """JSON-able form (``from_dict`` reads it back; results files record the model)."""
        d = {"name": self.name}
        if self.description:
            d["description"] = self.description
        return d | {f.name: f.to_dict() for f in self.factors}

    @classmethod
    def from_dict(cls, doc: dict, *, strict: bool = True, where: str = "") -> ErrorModel:
        """A checked model from a parsed file (``make_factor`` for ``strict``)."""
        where = f"{where}: " if where else ""
        if not isinstance(doc, dict):
            raise ValueError(f"{where}an error model is a table of factors, got {type(doc)}")
        factors = []
        for key, value in doc.items():
            if key in _META:
                if not isinstance(value, str | int):
                    raise ValueError(f"{where}{key} must be text, got {value!r}")
                continue
            if not isinstance(value, dict):
                raise ValueError(f"{where}unknown key {key!r} (a factor is a table; "
                                 f"other keys: {', '.join(_META)})")  # fmt: skip
            factors.append(make_factor(key, value, strict=strict, where=where))
        if not factors:
            raise ValueError(f"{where}no factors")
        return cls(tuple(factors), str(doc.get("name", "")), str(doc.get("description", "")))


PRESETS = tuple(sorted(p.stem for p in PRESET_DIR.glob("*.toml")))
"""Names of the bundled error models (files in ``mjx_gait/errormodels/``)."""


def _parse(path: Path) -> dict:
    text = path.read_text()
    if path.suffix == ".json":
        try:
            return json.loads(text)
        except json.JSONDecodeError as e:
            raise ValueError(f"{path}: not valid JSON: {e}") from None
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{path}: not valid TOML: {str(e).splitlines()[0]}") from None


def load(spec, *, strict: bool = True) -> ErrorModel:
    """An error model from a preset name (``PRESETS``), a ``.toml``/``.json`` path, a
    ``results.json`` of ``python -m mjx_gait.robust`` (the model its run recorded), a parsed
    dict or an ``ErrorModel``; bad input raises a one-line ``ValueError``."""
    if isinstance(spec, ErrorModel):
        return spec
    if isinstance(spec, dict):
        return ErrorModel.from_dict(spec, strict=strict, where="error model")
    if not isinstance(spec, str | Path):
        raise ValueError(f"an error model is a preset name or a file path, got {spec!r}")
    path = Path(spec)
    if isinstance(spec, str) and spec in PRESETS:
        path = PRESET_DIR / f"{spec}.toml"
    elif path.suffix not in SUFFIXES:
        raise ValueError(f"unknown error model {str(spec)!r}: not a preset "
                         f"({', '.join(PRESETS)}) nor a .toml/.json file")  # fmt: skip
    if not path.is_file():
        raise ValueError(f"error model file {str(path)!r} not found")
    doc = _parse(path)
    if path.suffix == ".json" and isinstance(doc.get("config"), dict):
        # a results.json of ``python -m mjx_gait.robust``: the error model its run recorded
        # (its floor included, as --friction/--restitution/--sigma set it); one written
        # before models were recorded ran the paper's floor N(mean, σ²) of its config
        cfg = doc["config"]
        if isinstance(cfg.get("error_model"), dict):
            doc = cfg["error_model"]
        elif "mean" in cfg and "sigma" in cfg:
            return load("paper").with_floor(cfg["mean"], cfg["sigma"])
        else:
            raise ValueError(f"{path}: a results file whose config records no error model")
    model = ErrorModel.from_dict(doc, strict=strict, where=str(path))
    if not model.name:
        model = ErrorModel(model.factors, path.stem, model.description)
    return model
