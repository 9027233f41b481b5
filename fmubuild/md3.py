"""FMI 3.0 modelDescription.xml and sources/buildDescription.xml from the same variable table as the
2.0 one: Float64 / Int32 variables, an independent variable `time`, ModelStructure by value reference
(outputs, continuous-state derivatives, initial unknowns), elements in md2.ELEMENT_ORDER.

Units come through TypeDefinitions (a Float64Type per unit and display unit, named in the variables'
declaredType) rather than unit attributes on the variables: both are FMI 3.0, and the first is what
every importer tried reads (the Rust fmi-schema 0.8 refuses a unit attribute on Float64)."""

from __future__ import annotations

from xml.sax.saxutils import quoteattr as a

from .cheaders import time_vr, value_attributes
from .md2 import default_experiment, header, log_categories, unit_definitions
from .spec import ModelSpec

TYPE3 = {"Real": "Float64", "Integer": "Int32"}


def type_name(unit: str, display_unit: str = "") -> str:
    return f"{unit} shown in {display_unit}" if display_unit else unit


def type_definitions(spec: ModelSpec) -> list[str]:
    pairs = sorted({("s", "")} | {(v.unit, v.display_unit) for v in spec.variables if v.type == "Real" and v.unit})
    out = ["  <TypeDefinitions>"]
    for unit, disp in pairs:
        d = f" displayUnit={a(disp)}" if disp else ""
        out.append(f"    <Float64Type name={a(type_name(unit, disp))} unit={a(unit)}{d}/>")
    out.append("  </TypeDefinitions>")
    return out


def model_description(spec: ModelSpec, token: str) -> str:
    by_name = {v.name: v for v in spec.variables}
    dd = "true" if spec.directional_derivatives else "false"
    caps = (f'canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="{dd}" '
            f'providesAdjointDerivatives="{dd}"')
    out = ['<?xml version="1.0" encoding="UTF-8"?>', *header(spec, "3.0", "instantiationToken", token, False)]
    if spec.has_model_exchange:
        out += [f'  <ModelExchange modelIdentifier={a(spec.identifier)} needsExecutionTool="false"',
                '    canBeInstantiatedOnlyOncePerProcess="false" needsCompletedIntegratorStep="false"',
                f"    {caps}/>"]
    out += [f'  <CoSimulation modelIdentifier={a(spec.identifier)} needsExecutionTool="false"',
            f'    canBeInstantiatedOnlyOncePerProcess="false" {caps}',
            '    canHandleVariableCommunicationStepSize="true" maxOutputDerivativeOrder="0"',
            '    providesIntermediateUpdate="false" canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="false"',
            '    providesEvaluateDiscreteStates="false"/>']
    out += unit_definitions(spec, time_unit=True) + type_definitions(spec) + log_categories(spec) + default_experiment(spec)
    out.append("  <ModelVariables>")
    out.append(f'    <Float64 name="time" valueReference="{time_vr(spec)}" causality="independent" '
               'variability="continuous" description="Simulation time" declaredType="s"/>')
    for v in spec.variables:
        attrs = [f"name={a(v.name)}", f'valueReference="{v.vr}"', f'causality="{v.causality}"',
                 f'variability="{v.variability}"']
        if v.causality == "parameter":
            attrs.append('initial="exact"')
        elif v.causality in ("output", "local"):
            attrs.append('initial="calculated"')
        attrs.append(f"description={a(v.description)}")
        if v.unit and v.type == "Real":
            attrs.append(f"declaredType={a(type_name(v.unit, v.display_unit))}")
        if v.derivative_of:
            attrs.append(f'derivative="{by_name[v.derivative_of].vr}"')
        attrs += value_attributes(v)
        out.append(f'    <{TYPE3[v.type]} {" ".join(attrs)}/>')
    out.append("  </ModelVariables>")

    def unknown(tag: str, name: str, deps: bool = True) -> str:
        if not deps:
            return f'    <{tag} valueReference="{by_name[name].vr}"/>'
        d = sorted(by_name[k].vr for k in spec.dependencies[name])
        return (f'    <{tag} valueReference="{by_name[name].vr}" dependencies="{" ".join(map(str, d))}" '
                f'dependenciesKind="{" ".join("dependent" for _ in d)}"/>')

    out.append("  <ModelStructure>")
    out += [unknown("Output", v.name) for v in spec.variables if v.causality == "output"]
    out += [unknown("ContinuousStateDerivative", n) for n in spec.derivatives]
    initial = sorted((by_name[v.name].vr, v.name) for v in spec.variables   # the states too (a local state)
                     if v.causality == "output" or v.derivative_of or v.name in spec.states)
    out += [unknown("InitialUnknown", n, deps=False) for _, n in initial]
    out += ["  </ModelStructure>", "</fmiModelDescription>"]
    return "\n".join(out) + "\n"


def build_description(spec: ModelSpec) -> str:
    """sources/buildDescription.xml: how to compile sources/ (read by `fmpy compile` and other tools)."""
    files = "\n".join(f'      <SourceFile name="{s}"/>' for s in spec.c_files(3))
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiBuildDescription fmiVersion="3.0">
  <BuildConfiguration modelIdentifier={a(spec.identifier)} description="C99; -fvisibility=hidden exports only the FMI functions">
    <SourceFileSet language="C99">
{files}
    </SourceFileSet>
  </BuildConfiguration>
</fmiBuildDescription>
"""
