"""The two models fmubuild knows: :func:`tailsitter` (tailsitter_fmu/variables.py and its C files)
and :func:`controller` (tailsitter_fmu/controller_variables.py), each a :class:`spec.ModelSpec` with
its generated headers and documentation (above spec, cheaders and documentation)."""

from __future__ import annotations

from .cheaders import controller_format_header, vehicle_params_header
from .documentation import controller_documentation, tailsitter_documentation
from .spec import ROOT, ModelSpec


VEHICLE_SOURCES: tuple[str, ...] = ("vehicle.c",)
VEHICLE_HEADERS: tuple[str, ...] = ("vehicle.h", "vehicle_eqs.h")


def vehicle_generated(with_value_references: bool) -> dict[str, str]:
    """vehicle_params.h for a model that uses the vehicle code (vehicle.c, vehicle_eqs.h)."""
    from tailsitter_fmu import variables as V

    return {"vehicle_params.h": vehicle_params_header(V.VEHICLE_PARAMETERS, with_value_references)}


def tailsitter() -> ModelSpec:
    """The TailSitter model: tailsitter_fmu/variables.py and fmu_src/{model,model_cs,solver,tailsitter}.c."""
    import sys

    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    from tailsitter_fmu import __version__
    from tailsitter_fmu import variables as V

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
