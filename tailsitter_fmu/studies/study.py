"""Parameter studies: the description (TOML file or dataclasses), its validation, and the run plan.

A study says *what* to compute for every run (its ``kind``: a phi-trim envelope, an open-loop FMU
run, or a closed-loop scenario), *which* parameters vary (full-factorial grids and/or random draws)
and *which figures* to collect per run.  It says nothing about *where* it runs: ``sweep.py``
executes the same study in-process, on a local Dask cluster or on a remote scheduler.

File format (docs/sweeps.md)::

    [study]
    name = "cg_vs_elevon"
    kind = "trim"                    # trim | fmu | scenario | sitl
    figures = ["peak_delta_deg", "max_speed"]   # default: the kind's default set
    seed = 1                         # random draws (Generator(SeedSequence([seed, hash(name)])))
    samples = 100                    # number of random draws (only with a dist)

    [parameters]                     # fixed overrides of the vehicle defaults for every run
    delta_max = 0.6

    [trim]                           # the computation: a table named after the kind
    theta_min_deg = 0.5
    theta_max_deg = 90.0
    n = 180

    [vary.ac_offset]                 # full factorial over every grid/values axis
    grid = [-0.03, -0.02, -0.01]     # or grid = {low = -0.03, high = -0.01, n = 5}; values = [...]
    [vary.mass]
    dist = "uniform"                 # normal (mean, std) | uniform (low, high) | lognormal (mean, std)
                                     # | integers (low, high: each integer from low to high equally likely)
    low = 0.8
    high = 1.2
    relative = true                  # numbers are factors of the nominal value: +-20 %

Every problem is a ``StudyError`` raised by ``load_study`` / ``Study.validate`` before any run
starts; its message names the file, the line (when the key can be located) and the key.
"""
from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from ..parameters import ParameterError, check, default_parameters, with_overrides
from ..variables import BY_NAME, PARAMETERS
from .errors import Err, Lines, RunFailed, StudyError, suggest
from .kinds import KINDS, FmuSpec, Kind, Outcome, ScenarioSpec, TrimSpec
from .task import Task

FORMAT_VERSION = 1
DISTRIBUTIONS = ("normal", "uniform", "lognormal", "integers")
MAX_RUNS = 1_000_000
INTEGER_PARAMETERS = tuple(n for n in PARAMETERS if BY_NAME[n].type == "Integer")


# --- derived quantities: one number that moves several parameters ------------------------------------

@dataclass(frozen=True)
class Derived:
    name: str
    description: str
    moves: tuple[str, ...]  # the parameters it sets

    def apply(self, nominal: Mapping[str, float], value: float) -> dict[str, float]:
        return {k: nominal[k] - value for k in self.moves}


DERIVED: dict[str, Derived] = {
    "cg_shift": Derived(
        "cg_shift",
        "move of the centre of gravity along b1 (m, > 0: forward); every arm measured from the CG moves by "
        "-cg_shift: ac_offset, a1_x, a2_x, p1_x, p2_x (ac_offset alone does not change any trim point: the "
        "b2 moment balance factors it out)",
        ("ac_offset", "a1_x", "a2_x", "p1_x", "p2_x")),
}


def _is_parameter(name: str) -> bool:
    return name in BY_NAME and BY_NAME[name].causality == "parameter"


# --- what varies -----------------------------------------------------------------------------------

@dataclass(frozen=True)
class Vary:
    """One varied quantity: a grid axis (``values``) or a distribution (``dist``).

    With ``relative = True`` every number (grid values, mean, std, low, high) is a factor of the
    nominal value: ``uniform(0.8, 1.2, relative=True)`` is a +-20 % perturbation.
    """

    name: str
    values: tuple[float, ...] | None = None
    dist: str | None = None
    mean: float | None = None
    std: float | None = None
    low: float | None = None
    high: float | None = None
    relative: bool = False

    @classmethod
    def grid(cls, name: str, values: Sequence[float], relative: bool = False) -> "Vary":
        return cls(name, values=tuple(float(v) for v in values), relative=relative)

    @classmethod
    def linspace(cls, name: str, low: float, high: float, n: int, relative: bool = False) -> "Vary":
        if not (isinstance(n, int) and n >= 1):
            raise StudyError(f"n = {n!r} must be an integer >= 1", key=f"vary.{name}")
        return cls.grid(name, _linspace(low, high, n), relative)

    @classmethod
    def normal(cls, name: str, std: float, mean: float | None = None, relative: bool = False) -> "Vary":
        return cls(name, dist="normal", mean=mean, std=std, relative=relative)

    @classmethod
    def uniform(cls, name: str, low: float, high: float, relative: bool = False) -> "Vary":
        return cls(name, dist="uniform", low=low, high=high, relative=relative)

    @classmethod
    def lognormal(cls, name: str, std: float, mean: float | None = None, relative: bool = False) -> "Vary":
        return cls(name, dist="lognormal", mean=mean, std=std, relative=relative)

    @classmethod
    def integers(cls, name: str, low: int, high: int) -> "Vary":
        """Each integer from ``low`` to ``high`` (both included) equally likely: seeds, replicates."""
        return cls(name, dist="integers", low=low, high=high)

    @property
    def is_grid(self) -> bool:
        return self.dist is None

    def centre(self, base: float) -> float:
        """The nominal value of this quantity (a grid's values are all checked separately)."""
        if self.dist in ("uniform", "integers"):
            c = 0.5 * (self.low + self.high)
        elif self.dist in ("normal", "lognormal"):
            c = self.mean if self.mean is not None else (1.0 if self.relative else base)
        else:
            return base
        return c * base if self.relative else c

    def points(self, base: float) -> list[float]:
        return [v * base if self.relative else v for v in (self.values or ())]

    def draw(self, base: float, seed: int, n: int) -> np.ndarray:
        """``n`` draws, reproducible from ``seed`` and independent of the other varied names."""
        rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence([seed, _name_key(self.name)])))
        mean = self.mean if self.mean is not None else (1.0 if self.relative else base)
        if self.dist == "normal":
            x = rng.normal(mean, self.std, n)
        elif self.dist == "integers":
            return rng.integers(int(self.low), int(self.high), n, endpoint=True).astype(float)
        elif self.dist == "uniform":
            x = rng.uniform(self.low, self.high, n)
        else:  # lognormal with the given mean and std of the variable itself
            s2 = math.log1p((self.std / mean) ** 2)
            x = rng.lognormal(math.log(mean) - 0.5 * s2, math.sqrt(s2), n)
        return x * base if self.relative else x


def _linspace(low: float, high: float, n: int) -> list[float]:
    """Equally spaced values, rounded to 12 significant digits (0.4, not 0.39999999999999997)."""
    return [float(f"{x:.12g}") for x in np.linspace(low, high, n)]


def _name_key(name: str) -> int:
    return int.from_bytes(hashlib.sha256(name.encode()).digest()[:8], "little")


def run_id(values: Mapping[str, float]) -> str:
    """Stable id of a run: a hash of its varied values (exact: float.hex)."""
    text = json.dumps(sorted((k, float(v).hex()) for k, v in values.items()))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Run:
    index: int
    id: str
    values: dict[str, float]  # varied name -> value (absolute)
    sample: int | None = None  # random draw number, None for a pure grid


# --- the study -------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Study:
    name: str
    kind: str
    computation: Any = None  # TrimSpec | FmuSpec | ScenarioSpec (default: the kind's defaults)
    vary: tuple[Vary, ...] = ()
    figures: tuple[str, ...] = ()  # default: the kind's default figures
    parameters: dict[str, float] = field(default_factory=dict)  # fixed overrides for every run
    seed: int = 0
    samples: int | None = None
    source: str | None = None
    _lines: Lines = field(default_factory=lambda: Lines(None), repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.computation is None and self.kind in KINDS:
            object.__setattr__(self, "computation", KINDS[self.kind].spec_type())
        if not self.figures and self.kind in KINDS:
            object.__setattr__(self, "figures", KINDS[self.kind].default_figures)
        object.__setattr__(self, "vary", tuple(self.vary))
        object.__setattr__(self, "figures", tuple(self.figures))

    @property
    def kind_impl(self) -> Kind:
        return KINDS[self.kind]

    @property
    def is_random(self) -> bool:
        return any(not v.is_grid for v in self.vary)

    @property
    def grid_axes(self) -> tuple[Vary, ...]:
        return tuple(v for v in self.vary if v.is_grid)

    @property
    def varied(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.vary)

    def nominal_overrides(self) -> dict[str, float]:
        return dict(self.parameters)

    def nominal(self) -> dict[str, float]:
        return with_overrides(default_parameters(), self.parameters)

    def base_value(self, name: str) -> float:
        if _is_parameter(name):
            return float(self.nominal()[name])
        if name in DERIVED:
            return 0.0
        inputs = self.kind_impl.inputs(self.computation)
        if name in inputs:
            return float(inputs[name])
        base = self.kind_impl.base_value(self.computation, name)   # an open name (a sitl study's ap.NAME)
        return math.nan if base is None else float(base)

    def is_input(self, name: str) -> bool:
        """Is ``name`` a setting of the computation (not a parameter or a derived quantity)?"""
        if _is_parameter(name) or name in DERIVED:
            return False
        impl = self.kind_impl
        return name in impl.inputs(self.computation) or impl.accepts(self.computation, name)

    def parameter_overrides(self, values: Mapping[str, float], nominal: Mapping[str, float] | None = None
                            ) -> dict[str, float]:
        """The parameter overrides of a run: [parameters], then the varied (and derived) values."""
        nominal = self.nominal() if nominal is None else nominal
        out = dict(self.parameters)
        for k, v in values.items():
            if _is_parameter(k):
                out[k] = float(v)
            elif k in DERIVED:
                out.update(DERIVED[k].apply(nominal, float(v)))
        return out

    def fingerprint(self, extra: str = "") -> str:
        """Hash of what every run computes (kind, computation, fixed parameters, figures).

        The varied values are not in it (they are in each run's id), so a study whose grid is
        extended, or whose samples grow, reuses the runs it already has.
        """
        comp = dataclasses.asdict(self.computation) if dataclasses.is_dataclass(self.computation) else self.computation
        if isinstance(comp, dict):
            late = getattr(type(self.computation), "FINGERPRINT_DEFAULTS", {})   # fields that joined later, at
            comp = {k: v for k, v in comp.items() if k != "base_dir"              # their defaults: a campaign of
                    and not (k in late and v == late[k])}                         # before keeps its fingerprint
        text = json.dumps({"v": FORMAT_VERSION, "kind": self.kind, "computation": comp,
                           "parameters": sorted((k, float(v).hex()) for k, v in self.parameters.items()),
                           "figures": list(self.figures), "extra": extra}, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    # --- validation -------------------------------------------------------------------------------

    def validate(self) -> "Study":
        """Raise StudyError for anything that would make the study fail as a whole. Returns self."""
        err = Err(self.source, self._lines)
        if not isinstance(self.name, str) or not self.name.strip():
            raise err("name must be a non-empty string", "study", "name")
        if self.kind not in KINDS:
            raise err(f"unknown kind {self.kind!r}{suggest(str(self.kind), list(KINDS))}; kinds: {', '.join(KINDS)}",
                      "study", "kind")
        impl = self.kind_impl
        if not isinstance(self.computation, impl.spec_type):
            raise err(f"computation must be a {impl.spec_type.__name__} for kind {self.kind!r}", self.kind)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise err(f"seed = {self.seed!r} must be an integer >= 0", "study", "seed")
        # fixed parameters
        for k, v in self.parameters.items():
            self._check_parameter_name(k, err, "parameters", k)
            _finite(v, err, "parameters", k)
            why = impl.refuses_parameter(k)
            if why:
                raise err(f"{k!r}: {why}", "parameters", k)
        nominal = self.nominal()
        try:
            check(nominal)
        except ParameterError as e:
            named = [k for k in self.parameters if re.search(rf"\b{re.escape(k)}\b", str(e))]
            raise err(f"the nominal vehicle is rejected: {e}", "parameters", *named[:1]) from None
        # figures
        avail = impl.available_figures(self.computation)
        if not self.figures:
            raise err("no figures to collect", "study", "figures")
        for f in self.figures:
            if f not in avail:
                raise err(f"unknown figure {f!r} for kind {self.kind!r}{suggest(str(f), list(avail))}; "
                          f"figures: {', '.join(avail)}", "study", "figures")
        if len(set(self.figures)) != len(self.figures):
            raise err("a figure is listed twice", "study", "figures")
        # what varies
        inputs = impl.inputs(self.computation)
        seen = set()
        for v in self.vary:
            path = ("vary", v.name)
            if v.name in seen:
                raise err(f"{v.name!r} is varied twice", *path)
            seen.add(v.name)
            if v.name in self.parameters:
                raise err(f"{v.name!r} is both fixed in [parameters] and varied", *path)
            is_param = _is_parameter(v.name) or v.name in DERIVED
            why = impl.refuses_parameter(v.name) if is_param else None
            if why:
                raise err(f"{v.name!r}: {why}", *path)
            if not is_param and v.name not in inputs and not impl.accepts(self.computation, v.name):
                options = list(PARAMETERS) + list(DERIVED) + list(inputs)
                what = f"parameter or {self.kind} setting" if inputs else "parameter"
                raise err(f"unknown {what} {v.name!r}{suggest(v.name, options)}", *path)
            why = None if is_param else impl.refuses_input(self.computation, v.name)
            if why:   # (the message names it)
                raise err(why, *path)
            if v.name in DERIVED:
                clash = [m for m in DERIVED[v.name].moves if m in self.varied]
                if clash:
                    raise err(f"{v.name!r} moves {', '.join(clash)}, which {'is' if len(clash) == 1 else 'are'} "
                              "varied too", *path)
            self._validate_vary(v, err, path, is_param)
        if self.is_random:
            if self.samples is None:
                raise err("a [vary] entry has a dist, so [study] samples (the number of draws) is required", "study")
            if isinstance(self.samples, bool) or not isinstance(self.samples, int) or self.samples < 1:
                raise err(f"samples = {self.samples!r} must be an integer >= 1", "study", "samples")
        elif self.samples is not None:
            raise err("samples is only meaningful with a random [vary] entry (dist = ...); this study is a pure grid",
                      "study", "samples")
        n = self.n_runs
        if n > MAX_RUNS:
            raise err(f"{n} runs exceed the limit of {MAX_RUNS}", "study")
        self._check_draws(err)
        # the computation, on the nominal vehicle
        impl.validate(self.computation, self.nominal_overrides(), err)
        # every grid point (random quantities at their centre) must be a vehicle the FMU accepts
        self._check_points(err)
        return self

    def _check_parameter_name(self, k: str, err: Err, *path: str) -> None:
        if not _is_parameter(k):
            raise err(f"unknown parameter {k!r}{suggest(k, PARAMETERS)}", *path)

    def _validate_vary(self, v: Vary, err: Err, path: tuple[str, ...], is_param: bool) -> None:
        if v.relative not in (True, False):
            raise err(f"relative = {v.relative!r} must be true or false", *path, "relative")
        base = self.base_value(v.name)
        if v.relative and math.isnan(base):
            raise err(f"relative = true, but {v.name!r} has no nominal value here (give absolute numbers)", *path,
                      "relative")
        if v.relative and base == 0.0:
            raise err(f"relative = true, but the nominal value of {v.name!r} is 0 (use absolute numbers)",
                      *path, "relative")
        if v.is_grid:
            if v.values is None:
                raise err("give one of grid = [...], values = [...] or dist = ...", *path)
            if len(v.values) == 0:
                raise err("empty grid: no values", *path)
            for x in v.values:
                _finite(x, err, *path, "grid")
            if len(set(v.values)) != len(v.values):
                dup = next(x for x in v.values if list(v.values).count(x) > 1)
                raise err(f"value {dup!r} appears twice in the grid", *path, "grid")
            integer = v.name in INTEGER_PARAMETERS or v.name in self.kind_impl.integer_inputs(self.computation)
            what = "parameter" if v.name in INTEGER_PARAMETERS else "setting"
            if integer:
                for x in v.points(base):
                    if x != int(x):
                        raise err(f"{v.name!r} is an integer {what}; {x!r} is not an integer", *path, "grid")
            if not is_param:
                for x in v.points(base):  # every value of a setting's grid is one the computation accepts
                    problem = self.kind_impl.check_input(self.computation, v.name, x)
                    if problem:
                        raise err(f"{v.name} = {x!r}: {problem}", *path, "grid")
            return
        if v.dist not in DISTRIBUTIONS:
            raise err(f"unknown distribution {v.dist!r}{suggest(str(v.dist), DISTRIBUTIONS)}; "
                      f"distributions: {', '.join(DISTRIBUTIONS)}", *path, "dist")
        if v.dist != "integers" and (v.name in INTEGER_PARAMETERS
                                     or v.name in self.kind_impl.integer_inputs(self.computation)):
            what = "parameter" if v.name in INTEGER_PARAMETERS else "setting"
            raise err(f"{v.name!r} is an integer {what}: use a grid or dist = \"integers\", not {v.dist!r}", *path,
                      "dist")
        if v.dist == "integers":
            if v.relative:
                raise err("dist = \"integers\" takes absolute numbers (relative = false)", *path, "relative")
            for k in ("low", "high"):
                x = getattr(v, k)
                if x is None:
                    raise err(f"dist = \"integers\" needs {k}", *path)
                if x != int(x):
                    raise err(f"{k} = {x!r} must be an integer for dist = \"integers\"", *path, k)
            if not v.low <= v.high:
                raise err(f"low = {v.low!r} must be <= high = {v.high!r}", *path, "low")
            for k in ("mean", "std"):
                if getattr(v, k) is not None:
                    raise err(f"{k} does not apply to dist = \"integers\" (it takes low, high)", *path, k)
            if not is_param:
                for x in (v.low, v.high):   # the ends of the range are values the computation accepts
                    problem = self.kind_impl.check_input(self.computation, v.name, float(x))
                    if problem:
                        raise err(f"{v.name} = {x!r}: {problem}", *path, "low" if x == v.low else "high")
            return
        need = {"normal": ("std",), "uniform": ("low", "high"), "lognormal": ("std",)}[v.dist]
        allowed = {"normal": ("mean", "std"), "uniform": ("low", "high"), "lognormal": ("mean", "std")}[v.dist]
        for k in ("mean", "std", "low", "high"):
            x = getattr(v, k)
            if x is None:
                if k in need:
                    raise err(f"dist = {v.dist!r} needs {k}", *path)
                continue
            if k not in allowed:
                raise err(f"{k} does not apply to dist = {v.dist!r} (it takes {', '.join(allowed)})", *path, k)
            _finite(x, err, *path, k)
        if v.dist in ("normal", "lognormal") and not v.std > 0:
            raise err(f"std = {v.std!r} must be > 0", *path, "std")
        if v.dist == "uniform" and not v.low < v.high:
            raise err(f"low = {v.low!r} must be < high = {v.high!r}", *path, "low")
        if v.dist == "lognormal":
            mean = v.mean if v.mean is not None else (1.0 if v.relative else base)
            if not mean > 0:
                raise err(f"a lognormal needs a mean > 0 (mean = {mean!r})", *path, "mean")

    def _check_draws(self, err: Err) -> None:
        """The smallest and the largest draw of every continuous distribution of a setting (wind, turbulence,
        an autopilot parameter ``ap.NAME`` against the PX4 build's range, ...) are values the computation
        accepts: a draw it would refuse is the study's error, before any run starts, not one run's failure."""
        for v in self.vary:
            if v.is_grid or v.dist == "integers" or _is_parameter(v.name) or v.name in DERIVED:
                continue    # (a grid's values and an integers range's ends are checked where they are read)
            d = v.draw(self.base_value(v.name), self.seed, self.samples)
            for s in dict.fromkeys((int(np.argmin(d)), int(np.argmax(d)))):
                problem = self.kind_impl.check_input(self.computation, v.name, float(d[s]))
                if problem:
                    raise err(f"{v.name}: draw {s + 1} of {self.samples} is {float(d[s])!r}: {problem} (narrow the "
                              f"distribution, or use a uniform inside the range)", "vary", v.name, "dist")

    def _check_points(self, err: Err) -> None:
        params = {v.name for v in self.vary if _is_parameter(v.name) or v.name in DERIVED}
        if not params:
            return
        nominal = self.nominal()
        base = {n: self.base_value(n) for n in params}
        centre = {v.name: v.centre(base[v.name]) for v in self.vary if not v.is_grid and v.name in params}
        axes = [(v.name, v.points(base[v.name])) for v in self.grid_axes if v.name in params]
        names = [a for a, _ in axes]
        for combo in itertools.product(*(pts for _, pts in axes)):
            point = dict(zip(names, combo))
            p = dict(nominal)
            p.update(self.parameter_overrides({**centre, **point}, nominal))
            try:
                check(p)
            except ParameterError as e:
                desc = ", ".join(f"{k} = {x:.6g}" for k, x in point.items())
                cen = ", ".join(f"{k} = {x:.6g}" for k, x in centre.items())
                what = f"grid point {desc}" if desc else f"the centre of the distributions ({cen})"
                if desc and cen:
                    what += f" (distributions at their centre: {cen})"
                key = ("vary", names[0]) if names else ("vary", next(iter(centre)))
                raise err(f"{what} is a vehicle the FMU rejects: {e}", *key) from None

    # --- the plan ---------------------------------------------------------------------------------

    @property
    def n_runs(self) -> int:
        n = 1
        for v in self.grid_axes:
            n *= len(v.values or ())
        return n * ((self.samples or 1) if self.is_random else 1)

    def plan(self) -> list[Run]:
        """Every run: the full factorial of the grid axes, times ``samples`` random draws.

        Draw ``s`` is the same at every grid point (common random numbers).  Deterministic.
        """
        base = {v.name: self.base_value(v.name) for v in self.vary}
        axes = [(v.name, v.points(base[v.name])) for v in self.grid_axes]
        ns = self.samples if self.is_random else 1
        draws = {v.name: v.draw(base[v.name], self.seed, ns) for v in self.vary if not v.is_grid}
        order = self.varied
        runs: list[Run] = []
        for combo in itertools.product(*(pts for _, pts in axes)):
            point = dict(zip((a for a, _ in axes), combo))
            for s in range(ns):
                vals = dict(point)
                for k, d in draws.items():
                    vals[k] = float(d[s])
                vals = {k: float(vals[k]) for k in order}
                runs.append(Run(len(runs), run_id(vals), vals, s if self.is_random else None))
        ids = [r.id for r in runs]
        if len(set(ids)) != len(ids):  # only possible with identical draws
            raise StudyError("two runs have identical values", self.source)
        return runs

    def tasks(self, runs: Sequence[Run], keep_trajectories: bool = False) -> list[Task]:
        impl = self.kind_impl
        inputs = {n for n in self.varied if self.is_input(n)}
        out = []
        fixed = self.nominal_overrides()
        nominal = self.nominal()
        for r in runs:
            iv = {k: v for k, v in r.values.items() if k in inputs}
            ov = self.parameter_overrides({k: v for k, v in r.values.items() if k not in inputs}, nominal)
            out.append(Task(r.id, r.index, self.kind, impl.with_inputs(self.computation, iv), ov,
                            fixed, self.figures, keep_trajectories and impl.trajectories))
        return out


def _finite(x: object, err: Err, *path: str) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise err(f"{x!r} is not a number", *path)
    if not math.isfinite(float(x)):
        raise err(f"{x!r} is not a finite number", *path)
    return float(x)


# --- reading a study file --------------------------------------------------------------------------

STUDY_KEYS = ("name", "kind", "seed", "samples", "figures", "description")
VARY_KEYS = ("grid", "values", "dist", "mean", "std", "low", "high", "relative")
TOP_TABLES = ("study", "parameters", "vary", *KINDS)


def load_study(path: str | Path) -> Study:
    """Read and validate a study TOML file (StudyError with file:line on any problem)."""
    p = Path(path)
    try:
        text = p.read_bytes().decode("utf-8")
    except OSError as e:
        raise StudyError(f"cannot read the study file: {e.strerror}", str(p)) from None
    except UnicodeDecodeError:
        raise StudyError("the study file is not UTF-8 text", str(p)) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        m = re.search(r"line (\d+)", str(e))
        raise StudyError(f"not valid TOML: {e}", str(p), int(m.group(1)) if m else None) from None
    return study_from_dict(data, source=str(p), text=text).validate()


def study_from_dict(data: Mapping[str, Any], source: str | None = None, text: str | None = None) -> Study:
    """Build a Study from the TOML tables (not yet validated: call ``.validate()``)."""
    lines = Lines(text)
    err = Err(source, lines)
    for k in data:
        if k not in TOP_TABLES:
            raise err(f"unknown table [{k}]{suggest(k, TOP_TABLES)}; tables: "
                      + ", ".join(f"[{t}]" for t in TOP_TABLES), k)
    st = data.get("study")
    if not isinstance(st, dict):
        raise err("missing table [study] (name, kind)", "study")
    for k in st:
        if k not in STUDY_KEYS:
            raise err(f"unknown key {k!r}{suggest(k, STUDY_KEYS)}; keys: {', '.join(STUDY_KEYS)}", "study", k)
    for k in ("name", "kind"):
        if k not in st:
            raise err(f"[study] needs {k}", "study")
        if not isinstance(st[k], str):
            raise err(f"{k} = {st[k]!r} must be a string", "study", k)
    kind = st["kind"]
    if kind not in KINDS:
        raise err(f"unknown kind {kind!r}{suggest(kind, list(KINDS))}; kinds: {', '.join(KINDS)}", "study", "kind")
    for other in KINDS:
        if other != kind and other in data:
            raise err(f"table [{other}] does not apply to kind = {kind!r} (use [{kind}])", other)
    figures = st.get("figures", ())
    if isinstance(figures, str) or not isinstance(figures, (list, tuple)) or not all(isinstance(f, str) for f in figures):
        raise err(f"figures = {figures!r} must be a list of names", "study", "figures")
    if "figures" in st and not figures:
        raise err("figures is empty", "study", "figures")
    params = data.get("parameters", {})
    if not isinstance(params, dict):
        raise err("[parameters] must be a table of name = value", "parameters")
    for k, v in params.items():
        if not (k in BY_NAME and BY_NAME[k].causality == "parameter"):
            raise err(f"unknown parameter {k!r}{suggest(k, PARAMETERS)}", "parameters", k)
        _finite(v, err, "parameters", k)
    comp = _computation(kind, data.get(kind, {}), err, source)
    vary_data = data.get("vary", {})
    if not isinstance(vary_data, dict):
        raise err("[vary] must hold tables [vary.<name>]", "vary")
    vary = [_vary(name, spec, err) for name, spec in _flatten_vary(vary_data)]
    return Study(name=st["name"], kind=kind, computation=comp, vary=tuple(vary), figures=tuple(figures),
                 parameters={k: float(v) for k, v in params.items()}, seed=st.get("seed", 0),
                 samples=st.get("samples"), source=source, _lines=lines)


def _flatten_vary(data: Mapping[str, Any], prefix: str = ""):
    """[vary.gust.speed] (nested tables) is the name "gust.speed", as is [vary."gust.speed"]."""
    for name, spec in data.items():
        full = prefix + name
        if isinstance(spec, dict) and spec and all(isinstance(x, dict) for x in spec.values()) \
                and not any(k in VARY_KEYS for k in spec):
            yield from _flatten_vary(spec, full + ".")
        else:
            yield full, spec


def _vary(name: str, spec: object, err: Err) -> Vary:
    path = ("vary", *name.split(".")) if "." in name and err._lines.find(("vary", name)) is None else ("vary", name)
    if not isinstance(spec, dict):
        raise err(f"[vary.{name}] must be a table (grid = [...], or dist = ...)", *path)
    for k in spec:
        if k not in VARY_KEYS:
            raise err(f"unknown key {k!r}{suggest(k, VARY_KEYS)}; keys: {', '.join(VARY_KEYS)}", *path, k)
    given = [k for k in ("grid", "values", "dist") if k in spec]
    if len(given) != 1:
        raise err("give exactly one of grid = [...], values = [...] or dist = \"normal\"|\"uniform\"|\"lognormal\""
                  + (f" (found {', '.join(given)})" if given else ""), *path)
    relative = spec.get("relative", False)
    if not isinstance(relative, bool):
        raise err(f"relative = {relative!r} must be true or false", *path, "relative")
    if given[0] in ("grid", "values"):
        g = spec[given[0]]
        for k in ("mean", "std", "low", "high"):
            if k in spec:
                raise err(f"{k} does not apply to a grid (for a range: grid = {{low = .., high = .., n = ..}})",
                          *path, k)
        if isinstance(g, dict):
            for k in g:
                if k not in ("low", "high", "n"):
                    raise err(f"unknown key {k!r} in a grid range{suggest(k, ('low', 'high', 'n'))} "
                              "(grid = {low = .., high = .., n = ..})", *path, given[0])
            for k in ("low", "high", "n"):
                if k not in g:
                    raise err(f"a grid range needs {k} (grid = {{low = .., high = .., n = ..}})", *path, given[0])
            lo, hi = _finite(g["low"], err, *path, given[0]), _finite(g["high"], err, *path, given[0])
            n = g["n"]
            if isinstance(n, bool) or not isinstance(n, int) or n < 1:
                raise err(f"n = {n!r} must be an integer >= 1", *path, given[0])
            if n > 1 and not lo < hi:
                raise err(f"empty range: low = {lo!r} must be < high = {hi!r}", *path, given[0])
            return Vary.grid(name, _linspace(lo, hi, n), relative)
        if not isinstance(g, list):
            raise err(f"{given[0]} = {g!r} must be a list of numbers or {{low, high, n}}", *path, given[0])
        if not g:
            raise err(f"empty {given[0]}: no values", *path, given[0])
        return Vary.grid(name, [_finite(x, err, *path, given[0]) for x in g], relative)
    dist = spec["dist"]
    if not isinstance(dist, str):
        raise err(f"dist = {dist!r} must be a string", *path, "dist")
    if dist not in DISTRIBUTIONS:
        raise err(f"unknown distribution {dist!r}{suggest(dist, DISTRIBUTIONS)}; "
                  f"distributions: {', '.join(DISTRIBUTIONS)}", *path, "dist")
    nums = {k: _finite(spec[k], err, *path, k) for k in ("mean", "std", "low", "high") if k in spec}
    return Vary(name, dist=dist, relative=relative, **nums)


def _computation(kind: str, data: object, err: Err, source: str | None) -> Any:
    impl = KINDS[kind]
    if not isinstance(data, dict):
        raise err(f"[{kind}] must be a table", kind)
    if kind == "scenario":
        return _scenario_spec(data, err, source)
    if kind == "sitl":
        from .sitl_kind import parse_spec

        return parse_spec(data, err, source)
    names = [f.name for f in fields(impl.spec_type)]
    kwargs: dict[str, Any] = {}
    for k, v in data.items():
        if k not in names:
            raise err(f"unknown key {k!r}{suggest(k, names)}; keys: {', '.join(names)}", kind, k)
        default = getattr(impl.spec_type(), k)
        if isinstance(default, str):
            if not isinstance(v, str):
                raise err(f"{k} = {v!r} must be a string", kind, k)
            kwargs[k] = v
        elif isinstance(default, int) and not isinstance(default, bool) and k in ("n", "branch"):
            if isinstance(v, bool) or not isinstance(v, int):
                raise err(f"{k} = {v!r} must be an integer", kind, k)
            kwargs[k] = v
        else:
            kwargs[k] = _finite(v, err, kind, k)
    return impl.spec_type(**kwargs)


def _scenario_spec(data: Mapping[str, Any], err: Err, source: str | None) -> ScenarioSpec:
    simple = ("name", "design", "success_max_position_error", "controller_fmu")
    settings: dict[str, Any] = {}
    kwargs: dict[str, Any] = {"base_dir": str(Path(source).parent) if source else "."}
    for k, v in data.items():
        if isinstance(v, dict):  # [scenario.gust] speed = 3  ->  "gust.speed"
            for kk, vv in v.items():  # strings and booleans (turbulence.intensity, controller.weathervane) as they are
                settings[f"{k}.{kk}"] = vv if isinstance(vv, (str, bool)) else _finite(vv, err, "scenario", k, kk)
        elif k in ("name", "design"):
            if not isinstance(v, str):
                raise err(f"{k} = {v!r} must be a string", "scenario", k)
            kwargs[k] = v
        elif k == "success_max_position_error":
            kwargs[k] = _finite(v, err, "scenario", k)
        elif k == "controller_fmu":
            if not isinstance(v, bool):
                raise err(f"{k} = {v!r} must be true (the controller FMU) or false (the Python controller)",
                          "scenario", k)
            kwargs[k] = v
        else:
            raise err(f"unknown key {k!r}{suggest(k, simple)}; keys: {', '.join(simple)}, and tables "
                      "[scenario.<table>] overriding the scenario's own (gust, transition, ...)", "scenario", k)
    return ScenarioSpec(settings=settings, **kwargs)


__all__ = ["Study", "Vary", "Derived", "DERIVED", "Run", "Task", "TrimSpec", "FmuSpec", "ScenarioSpec", "StudyError", "RunFailed",
           "Outcome", "KINDS", "DISTRIBUTIONS", "load_study", "study_from_dict", "run_id"]
