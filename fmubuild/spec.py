"""What one model is to the build: its variable table, C sources and modelDescription metadata.

build.py builds any model given as a :class:`ModelSpec`; :func:`tailsitter` is the TailSitter's,
made from the single variable table ``tailsitter_fmu/variables.py``.  A second model (a controller,
say) is a second spec over its own variable table and C files; the FMI core and layers are shared
(docs/fmi.md, "How a model plugs in").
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


VEHICLE_SOURCES: tuple[str, ...] = ("vehicle.c",)
VEHICLE_HEADERS: tuple[str, ...] = ("vehicle.h", "vehicle_eqs.h")


def vehicle_generated(with_value_references: bool) -> dict[str, str]:
    """vehicle_params.h for a model that uses the vehicle code (vehicle.c, vehicle_eqs.h)."""
    from tailsitter_fmu import variables as V

    from .cheaders import vehicle_params_header

    return {"vehicle_params.h": vehicle_params_header(V.VEHICLE_PARAMETERS, with_value_references)}


def generated_headers(spec: "ModelSpec") -> dict[str, str]:
    """Every generated header of a model's FMU besides variables.h and fmu_config.h: the core's
    start_format.h (fmu_start.c reads an exported FMU's start values, docs/export.md) and the model's own."""
    import sys

    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    from .cheaders import start_format_header

    return {"start_format.h": start_format_header(), **spec.generated}


def tailsitter() -> ModelSpec:
    """The TailSitter model: tailsitter_fmu/variables.py and fmu_src/{model,model_cs,solver,tailsitter}.c."""
    import sys

    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    from tailsitter_fmu import __version__
    from tailsitter_fmu import variables as V

    from .documentation import tailsitter_documentation

    return ModelSpec(
        identifier=V.MODEL_IDENTIFIER, name=V.MODEL_NAME,
        description=("Phi-theory twin-propeller tail sitter (Lustosa, Defay, Moschetta, JGCD 2019): singularity-free "
                     "aerodynamics over 360 deg of angle of attack and sideslip, propwash, elevons, propeller thrust, "
                     "torque and gyroscopic effects, 6-DOF rigid body with quaternion attitude"),
        version=__version__, variables=V.VARIABLES, units=V.UNITS, states=V.STATES, dependencies=V.DEPENDENCIES,
        integer_vr_base=V.INTEGER_VR_BASE,
        sources=("model.c", "model_cs.c", "solver.c", "tailsitter.c") + VEHICLE_SOURCES,
        headers=("model.h", "model_eqs.h", "solver.h", "tailsitter.h") + VEHICLE_HEADERS,
        data_header="tailsitter.h", generated=vehicle_generated(True),
        default_experiment={"startTime": 0.0, "stopTime": 10.0, "tolerance": 1e-6, "stepSize": 0.01},
        documentation=tailsitter_documentation,
        author="tailsitter_fmu developers", license="BSD-2-Clause", generation_tool="tailsitter_fmu build.py")


def controller() -> ModelSpec:
    """The TailSitter's reference controller (tailsitter_fmu/controller_variables.py and
    fmu_src/{controller,ctl_law,ctl_data}.c over the shared vehicle code): Co-Simulation only, its
    design in resources/controller.dat (build.py writes the default one)."""
    import sys

    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    from tailsitter_fmu import __version__
    from tailsitter_fmu import controller_variables as C

    from .cheaders import controller_format_header
    from .documentation import controller_documentation

    return ModelSpec(
        identifier=C.MODEL_IDENTIFIER, name=C.MODEL_NAME,
        description=("Reference flight controller of the TailSitter FMU: gain-scheduled LQR over the whole envelope "
                     "(hover to cruise) with force-trim feedforward, wind estimate, conditional integration and the "
                     "weathervane heading law; design and reference profiles in resources/controller.dat"),
        version=__version__, variables=C.VARIABLES, units=V_UNITS(), states=(), dependencies=C.DEPENDENCIES,
        integer_vr_base=C.INTEGER_VR_BASE,
        sources=("controller.c", "ctl_law.c", "ctl_data.c") + VEHICLE_SOURCES,
        headers=("controller.h", "ctl_law.h", "ctl_data.h") + VEHICLE_HEADERS,
        data_header="controller.h", generated={**vehicle_generated(False), "ctl_format.h": controller_format_header()},
        directional_derivatives=False,
        default_experiment={"startTime": 0.0, "stopTime": 35.0, "stepSize": 0.01},
        documentation=controller_documentation,
        author="tailsitter_fmu developers", license="BSD-2-Clause", generation_tool="tailsitter_fmu build.py")


def V_UNITS():
    from tailsitter_fmu.variables import UNITS

    return UNITS
