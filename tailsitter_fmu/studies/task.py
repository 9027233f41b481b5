"""One run of a study as a worker gets it (``Task``): below both the study (study.py, which makes the
tasks) and the kinds (kinds.py, which evaluate them)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Task:
    """Everything a worker needs for one run (small: no FMU bytes, no study file)."""

    id: str
    index: int
    kind: str
    spec: Any  # the computation with this run's settings applied
    overrides: dict[str, float]  # parameter overrides of this run (fixed [parameters] + varied values)
    nominal: dict[str, float]  # the fixed [parameters] alone (the nominal vehicle)
    figures: tuple[str, ...]
    keep_trajectory: bool = False
