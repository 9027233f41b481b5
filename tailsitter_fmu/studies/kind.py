"""The base of every study kind (kinds.py, sitl_kind.py): what one computation returns (``Outcome``) and what
a kind declares (``Kind``)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .errors import Err
from .task import Task


@dataclass(frozen=True)
class Outcome:
    """What one computation returns: its figures, optionally the trajectory, and NaN reasons; a kind with
    ``notes`` may add a line of text (a sitl flight: why it crashed) and files to keep beside the run
    (suffix -> bytes, written as DIR/runs/<id><suffix> by the client)."""

    figures: dict[str, float]
    trajectory: np.ndarray | None = None
    reasons: dict[str, str] = field(default_factory=dict)
    note: str | None = None
    files: dict[str, bytes] = field(default_factory=dict)


class Kind:
    """A kind of computation: its spec type, figures, variable inputs, validation and evaluation."""

    name: str = ""
    spec_type: type = object
    figures: dict[str, str] = {}
    default_figures: tuple[str, ...] = ()
    needs_fmu: bool = False
    trajectories: bool = False
    optional_figures: frozenset[str] = frozenset()   # may be missing (None) in a completed run
    notes: bool = False                              # its runs carry a note (a column of results.csv)
    default_workers: int | None = None               # local workers when the command is not told (None: 2)

    def needs_controller(self, spec: Any) -> bool:
        """Does a run fly through the controller FMU (which the sweep then ships to the workers)?"""
        return False

    def inputs(self, spec: Any) -> dict[str, float]:
        """Numeric settings of the computation that a [vary] entry may name (beside parameters)."""
        return {}

    def with_inputs(self, spec: Any, values: Mapping[str, float]) -> Any:
        return replace(spec, **values) if values else spec

    def integer_inputs(self, spec: Any = None) -> frozenset[str]:
        """Settings that take integers only (a grid of them, or dist = "integers")."""
        return frozenset()

    def accepts(self, spec: Any, name: str) -> bool:
        """Is ``name``, not among :meth:`inputs`, a setting [vary] may still name (an open family of names,
        such as a sitl study's autopilot parameters ``ap.NAME``)?"""
        return False

    def refuses_input(self, spec: Any, name: str) -> str | None:
        """Why the setting ``name`` (one of :meth:`inputs` or :meth:`accepts`) cannot be varied here (None: it
        can), e.g. an autopilot parameter the autopilot's build does not have."""
        return None

    def base_value(self, spec: Any, name: str) -> float | None:
        """The nominal value of an open name of :meth:`accepts` (None: unknown, so no relative variation)."""
        return None

    def refuses_parameter(self, name: str) -> str | None:
        """Why this kind cannot take the FMU parameter ``name`` in [parameters] or [vary] (None: it can)."""
        return None

    def check_input(self, spec: Any, name: str, value: float) -> str | None:
        """Why ``value`` is not acceptable for the setting ``name`` (None if it is)."""
        return None

    def available_figures(self, spec: Any) -> dict[str, str]:
        return self.figures

    def validate(self, spec: Any, overrides: Mapping[str, float], err: Err) -> None:
        """Check the computation on the nominal vehicle; raise StudyError via ``err``."""

    def evaluate(self, task: Task, fmu: Any, controller: Any = None) -> Outcome:
        """Run one task (``fmu``: an Unpacked FMU for kinds that need one, else None; ``controller``:
        the Unpacked controller FMU for kinds that need it)."""
        raise NotImplementedError
