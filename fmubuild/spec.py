"""What one model is to the build: its variable table, C sources and modelDescription metadata.

build.py builds any model given as a :class:`ModelSpec`; models.py makes the TailSitter's and the
controller's specs (from the single variable tables ``tailsitter_fmu/variables.py`` and
``controller_variables.py``).  A second model is a second spec over its own variable table and C
files; the FMI core and layers are shared (docs/fmi.md, "How a model plugs in").  This module is the
bottom of fmubuild: the generators (cheaders, documentation, md2, md3, package) read a spec.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

ROOT = Path(__file__).resolve().parent.parent
SRC = ROOT / "fmu_src"

# The model-independent C files every FMU carries, and the FMI layer of each version.
CORE_SOURCES: tuple[str, ...] = ("fmu_core.c", "fmu_start.c")
CORE_HEADERS: tuple[str, ...] = ("fmu_core.h", "fmu_model.h")
LAYER_SOURCE: dict[int, str] = {2: "fmi2.c", 3: "fmi3.c"}

LOG_CATEGORIES: tuple[tuple[str, str], ...] = (
    ("logStatusWarning", "Warnings: input saturation (once per input)"),
    ("logStatusError", "Errors: rejected calls, arguments and parameters (always on)"),
    ("logCalls", "Every FMI call (debug)"),
)


@dataclass(frozen=True)
class ModelSpec:
    identifier: str                       # modelIdentifier: binary and C prefix-free name
    name: str                             # modelName
    description: str                      # modelDescription's description attribute
    version: str
    variables: Sequence[Any]              # rows with name, vr, type ("Real"/"Integer"), causality, variability,
                                          # description, unit, display_unit, start, min, max, derivative_of, c_name
    units: Mapping[str, tuple[Mapping[str, int], Mapping[str, float]]]
    states: Sequence[str] = ()            # continuous states (names of variables), in the C state order
    dependencies: Mapping[str, Sequence[str]] = field(default_factory=dict)   # unknown -> knowns (ModelStructure)
    integer_vr_base: int = 1000
    sources: Sequence[str] = ()           # the model's own C files (in fmu_src/)
    headers: Sequence[str] = ()           # the model's own headers (in fmu_src/)
    data_header: str = ""                 # the header defining ModelData (included by the core via fmu_config.h)
    log_categories: Sequence[tuple[str, str]] = LOG_CATEGORIES
    default_experiment: Mapping[str, float] = field(default_factory=dict)
    documentation: Callable[["ModelSpec", int], str] | None = None   # documentation/index.html for an FMI version
    resources: Path | None = None         # a directory copied into the FMU's resources/
    generated: Mapping[str, str] = field(default_factory=dict)   # more generated headers: file name -> text
    directional_derivatives: bool = True  # the model has a jvp (provides directional/adjoint derivatives)
    author: str = ""
    license: str = ""
    generation_tool: str = "build.py"

    @property
    def derivatives(self) -> tuple[str, ...]:
        """The derivative variables, in the order of the states."""
        of = {v.derivative_of: v.name for v in self.variables if v.derivative_of}
        return tuple(of[s] for s in self.states)

    @property
    def inputs(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.variables if v.causality == "input")

    @property
    def has_model_exchange(self) -> bool:
        return len(self.states) > 0

    def c_files(self, fmi_version: int) -> tuple[str, ...]:
        """The C sources of this model's FMU for an FMI version, as compiled and as shipped."""
        return tuple(self.sources) + CORE_SOURCES + (LAYER_SOURCE[fmi_version],)

    def h_files(self) -> tuple[str, ...]:
        return tuple(self.headers) + CORE_HEADERS
