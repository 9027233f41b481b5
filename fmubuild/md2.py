"""FMI 2.0 modelDescription.xml from a model's variable table.

The elements of fmiModelDescription come in ELEMENT_ORDER, the order in which the FMI Library (FMI
Compliance Checker, OMSimulator, PyFMI, ...) reads them: it skips a ModelExchange placed after
CoSimulation, although the XSD allows either order."""

from __future__ import annotations

from xml.sax.saxutils import quoteattr as a

from .cheaders import num, value_attributes
from .spec import ModelSpec

ELEMENT_ORDER: tuple[str, ...] = ("ModelExchange", "CoSimulation", "UnitDefinitions", "TypeDefinitions",
                                  "LogCategories", "DefaultExperiment", "VendorAnnotations", "ModelVariables",
                                  "ModelStructure")


def unit_definitions(spec: ModelSpec, indent: str = "  ", time_unit: bool = False) -> list[str]:
    used = {v.unit for v in spec.variables if v.unit} | ({"s"} if time_unit else set())
    units = dict(spec.units)
    if time_unit and "s" not in units:
        units["s"] = ({"s": 1}, {})
    if not used:
        return []
    out = [f"{indent}<UnitDefinitions>"]
    for name, (base, displays) in units.items():
        if name not in used:
            continue
        attrs = " ".join(f'{k}="{e}"' for k, e in base.items())
        out.append(f"{indent}  <Unit name={a(name)}>")
        out.append(f"{indent}    <BaseUnit {attrs}/>" if attrs else f"{indent}    <BaseUnit/>")
        out += [f'{indent}    <DisplayUnit name={a(dn)} factor="{num(f)}"/>' for dn, f in displays.items()]
        out.append(f"{indent}  </Unit>")
    out.append(f"{indent}</UnitDefinitions>")
    return out


def log_categories(spec: ModelSpec) -> list[str]:
    return ["  <LogCategories>", *[f'    <Category name="{n}" description={a(d)}/>' for n, d in spec.log_categories],
            "  </LogCategories>"]


def default_experiment(spec: ModelSpec) -> list[str]:
    if not spec.default_experiment:
        return []
    attrs = " ".join(f'{k}="{v!r}"' for k, v in spec.default_experiment.items())
    return [f"  <DefaultExperiment {attrs}/>"]


def header(spec: ModelSpec, fmi_version: str, token_attr: str, guid: str, n_event_indicators: bool) -> list[str]:
    return [f'<fmiModelDescription fmiVersion="{fmi_version}" modelName={a(spec.name)} {token_attr}={a(guid)}',
            f"  description={a(spec.description)}",
            f"  generationTool={a(spec.generation_tool)} version={a(spec.version)} variableNamingConvention=\"flat\"",
            ('  numberOfEventIndicators="0" ' if n_event_indicators else "  ")
            + f"author={a(spec.author)} license={a(spec.license)}>"]


def model_description(spec: ModelSpec, guid: str) -> str:
    index = {v.name: i + 1 for i, v in enumerate(spec.variables)}
    files = spec.c_files(2)
    common = ('canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="false" '
              'canGetAndSetFMUstate="true" canSerializeFMUstate="true" '
              f'providesDirectionalDerivative="{"true" if spec.directional_derivatives else "false"}"')
    sources = ["    <SourceFiles>", *[f'      <File name="{s}"/>' for s in files], "    </SourceFiles>"]
    out = ['<?xml version="1.0" encoding="UTF-8"?>', *header(spec, "2.0", "guid", guid, True)]
    if spec.has_model_exchange:
        out += [f'  <ModelExchange modelIdentifier={a(spec.identifier)} needsExecutionTool="false"',
                f'    completedIntegratorStepNotNeeded="true" {common}>', *sources, "  </ModelExchange>"]
    out += [f'  <CoSimulation modelIdentifier={a(spec.identifier)} needsExecutionTool="false"',
            '    canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0"',
            f'    canRunAsynchronuously="false" {common}>', *sources, "  </CoSimulation>"]
    out += unit_definitions(spec) + log_categories(spec) + default_experiment(spec)
    out.append("  <ModelVariables>")
    for i, v in enumerate(spec.variables, start=1):
        attrs = [f"name={a(v.name)}", f'valueReference="{v.vr}"', f'causality="{v.causality}"',
                 f'variability="{v.variability}"']
        if v.causality == "parameter":
            attrs.append('initial="exact"')
        elif v.causality in ("output", "local"):
            attrs.append('initial="calculated"')
        attrs.append(f"description={a(v.description)}")
        t = [f"unit={a(v.unit)}"] if v.unit and v.type == "Real" else []
        if v.display_unit:
            t.append(f"displayUnit={a(v.display_unit)}")
        if v.derivative_of:
            t.append(f'derivative="{index[v.derivative_of]}"')
        t += value_attributes(v)
        out.append(f"    <!-- index {i} -->")
        out.append(f'    <ScalarVariable {" ".join(attrs)}>')
        out.append(f'      <{v.type} {" ".join(t)}/>' if t else f"      <{v.type}/>")
        out.append("    </ScalarVariable>")
    out.append("  </ModelVariables>")

    def unknown(name: str) -> str:
        deps = sorted(index[d] for d in spec.dependencies[name])
        return (f'      <Unknown index="{index[name]}" dependencies="{" ".join(map(str, deps))}" '
                f'dependenciesKind="{" ".join("dependent" for _ in deps)}"/>')

    out += ["  <ModelStructure>", "    <Outputs>"]
    out += [unknown(v.name) for v in spec.variables if v.causality == "output"]
    out.append("    </Outputs>")
    if spec.derivatives:
        out += ["    <Derivatives>", *[unknown(n) for n in spec.derivatives], "    </Derivatives>"]
    # outputs, state derivatives and the continuous states (a state need not be an output: FMI 2.0, 2.2.8)
    initial = sorted(index[v.name] for v in spec.variables
                     if v.causality == "output" or v.derivative_of or v.name in spec.states)
    out += ["    <InitialUnknowns>", *[f'      <Unknown index="{i}"/>' for i in initial], "    </InitialUnknowns>"]
    out += ["  </ModelStructure>", "</fmiModelDescription>"]
    return "\n".join(out) + "\n"
