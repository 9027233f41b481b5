"""The loaded flights ("runs") shown together on one shared timeline.

Run 0 is the primary flight (HUD, camera, readouts); further runs are drawn as ghost vehicles and
overlaid in the plots.  Each run keeps its own time axis; at a timeline time t every run is shown
at t clamped to its own record.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from .loading import Trajectory
from .playback import TrajectorySampler
from .signals import derived_columns

FloatArray = npt.NDArray[np.float64]

# (name, hex colour of plots and path, wing colour of the vehicle, opacity of the vehicle).  Ghosts are
# tinted, opaque: translucent double-sided meshes cost two passes each in software WebGL and look muddled
RUN_STYLES: tuple[tuple[str, str, tuple[int, int, int], float], ...] = (
    ("primary", "#1f5fbf", (232, 232, 224), 1.0),
    ("ghost teal", "#0a9396", (110, 205, 230), 1.0),
    ("ghost amber", "#c77c02", (245, 190, 90), 1.0),
    ("ghost violet", "#7b3fbf", (200, 160, 240), 1.0),
)
MAX_RUNS = 8


class RunsError(ValueError):
    """A request on the set of runs that cannot be honoured (too many runs, unknown run)."""


@dataclass
class Run:
    """One flight: its trajectory, sampler, derived signals and display style."""

    traj: Trajectory
    index: int
    ground_d: float = 0.0
    sampler: TrajectorySampler = field(init=False)
    columns: dict[str, FloatArray] = field(init=False)

    def __post_init__(self) -> None:
        self.sampler = TrajectorySampler(self.traj)
        self.columns = {**self.traj.columns, **derived_columns(self.traj.columns, self.ground_d)}

    @property
    def name(self) -> str:
        return self.traj.name

    @property
    def style(self) -> tuple[str, str, tuple[int, int, int], float]:
        return RUN_STYLES[self.index % len(RUN_STYLES)]

    @property
    def color(self) -> str:
        return self.style[1]

    def value_at(self, name: str, t: float) -> float:
        """Linear interpolation of a column (derived ones included) at t, clamped; nan if absent."""
        c = self.columns.get(name)
        if c is None:
            return float("nan")
        return float(np.interp(t, self.traj.time, c))


class RunSet:
    """An ordered list of runs and their shared timeline [t0, t1]."""

    def __init__(self, trajs: Sequence[Trajectory], ground_d: float = 0.0) -> None:
        if not trajs:
            raise RunsError("at least one trajectory is needed")
        if len(trajs) > MAX_RUNS:
            raise RunsError(f"{len(trajs)} runs: at most {MAX_RUNS} can be compared at once")
        self.ground_d = float(ground_d)
        self.runs = [Run(t, i, self.ground_d) for i, t in enumerate(trajs)]

    def __len__(self) -> int:
        return len(self.runs)

    def __getitem__(self, i: int) -> Run:
        return self.runs[i]

    def __iter__(self):  # type: ignore[no-untyped-def]
        return iter(self.runs)

    @property
    def primary(self) -> Run:
        return self.runs[0]

    @property
    def t0(self) -> float:
        return min(r.traj.t0 for r in self.runs)

    @property
    def t1(self) -> float:
        return max(r.traj.t1 for r in self.runs)

    @property
    def duration(self) -> float:
        return self.t1 - self.t0

    def step(self) -> float:
        """A slider step: the primary run's median sample interval (bounded)."""
        traj = self.primary.traj
        dts = np.diff(traj.time)
        dts = dts[dts > 0]
        step = float(np.median(dts)) if dts.size else 0.01
        return max(step, self.duration / 20000.0, 1e-4)

    def sample_times(self) -> FloatArray:
        """The primary run's sample times (for stepping sample by sample)."""
        return self.primary.traj.time

    def with_added(self, traj: Trajectory) -> "RunSet":
        return RunSet([r.traj for r in self.runs] + [traj], self.ground_d)

    def without(self, index: int) -> "RunSet":
        if not 0 <= index < len(self.runs):
            raise RunsError(f"no run #{index}")
        if len(self.runs) == 1:
            raise RunsError("the only run cannot be removed (load another file instead)")
        return RunSet([r.traj for i, r in enumerate(self.runs) if i != index], self.ground_d)

    def positions(self) -> FloatArray:
        """Viewer-frame positions of every run stacked (for the ground extent and the overview)."""
        return np.concatenate([r.sampler.pos_view for r in self.runs])
