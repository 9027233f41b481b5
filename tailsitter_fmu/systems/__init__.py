"""System files for the closed loop of the TailSitter FMU and its controller FMU, read by any master
that reads them (docs/controller_fmu.md):

* ``write_ssp``: an SSP 1.0 archive (``TailSitterClosedLoop.ssp``): ``SystemStructure.ssd`` with both
  FMUs as components (the FMUs inside, under ``resources/``), their connections, the parameter set
  of the flight (the plant's initial state: the trim of the profile's first point, and the
  controller's profile) and the default experiment (start, stop, fixed step as an OSP annotation);
* ``write_osp``: an ``OspSystemStructure.xml`` for libcosim / the Open Simulation Platform, with the
  same simulators, connections and initial values, next to the two FMUs it names.

Connections: every TailSitter output the controller observes goes to the controller input of the
same name (``controller_variables.OBSERVED``), and the controller's omega1, omega2, delta1, delta2 to
the TailSitter inputs of the same names.  The TailSitter's wind inputs stay unconnected (0: calm
air): these systems fly the profile in still air.
"""

from __future__ import annotations

import math
import numbers
import os
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from ..controller_variables import ACTUATORS, OBSERVED
from ..files import atomic_write
from ..flight.controller_export import PROFILE_COLUMNS, read_fmu
from ..linearize import OperatingPoint, initial_parameters
from ..variables import BY_NAME, VEHICLE_PARAMETERS

PLANT, CONTROLLER = "plant", "controller"
SSD_NS = ('xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
          'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
          'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
          'xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations"')


@dataclass(frozen=True)
class Flight:
    """What a system file flies: the start values of both FMUs and the experiment."""

    name: str
    plant: dict[str, float | int]       # TailSitter parameters (initial state, solver, vehicle changes)
    controller: dict[str, int]          # TailSitterController parameters (profile)
    start: float
    stop: float
    step: float

    @property
    def connections(self) -> list[tuple[str, str, str, str]]:
        """(from element, from connector, to element, to connector)."""
        return ([(PLANT, n, CONTROLLER, n) for n in OBSERVED] + [(CONTROLLER, n, PLANT, n) for n in ACTUATORS])


def flight(controller_fmu: str | Path, profile: int = 1) -> Flight:
    """The flight of ``profile`` of a controller FMU's data file: the TailSitter starts at the level
    trim of the profile's first point (its speed along its heading, the data file's trim table, as
    flight/plan.py starts a scenario), at its position and heading; the vehicle parameters that
    differ from the TailSitter's defaults are set as the controller was designed for them."""
    if isinstance(profile, bool) or not isinstance(profile, numbers.Integral):
        raise TypeError(f"profile = {profile!r} must be an integer (1 .. the data file's profiles)")
    profile = int(profile)
    data = read_fmu(controller_fmu)
    if not 1 <= profile <= len(data.profiles):
        raise ValueError(f"{controller_fmu}: profile {profile} is not one of 1 .. {len(data.profiles)}")
    prof = data.profiles[profile - 1]
    row = dict(zip(PROFILE_COLUMNS, prof.rows[0].tolist()))
    yaw = row["yaw"]
    V0 = max(0.0, math.cos(yaw) * row["vel_n"] + math.sin(yaw) * row["vel_e"])
    tr = data.trim
    V = min(V0, float(tr[-1, 0]))
    op = OperatingPoint(theta=float(np.interp(V, tr[:, 0], tr[:, 1])), V=V,
                        omega=float(np.interp(V, tr[:, 0], tr[:, 2])), delta=float(np.interp(V, tr[:, 0], tr[:, 3])))
    init = initial_parameters(op, np.zeros(12))
    init.update(pos_n0=row["pos_n"], pos_e0=row["pos_e"], pos_d0=row["pos_d"], yaw0=yaw)
    plant: dict[str, float | int] = {k: float(v) for k, v in init.items()}
    for k in VEHICLE_PARAMETERS:
        if data.vehicle[k] != BY_NAME[k].start:
            plant[k] = float(data.vehicle[k])
    plant["solver"] = 0
    plant.update(prof.plant)   # the profile's plant settings (the mission: actuator lags and ground contact on)
    t = prof.rows[:, 0]
    step = float(t[1] - t[0]) if t.size > 1 else 0.01
    return Flight(name=prof.name or f"profile {profile}", plant=plant, controller={"profile": profile},
                  start=float(t[0]), stop=float(t[-1]), step=step)


def _num(v: float) -> str:
    return repr(float(v))


def _ssv(name: str, values: Mapping[str, float | int]) -> list[str]:
    out = ["          <ssd:ParameterBinding>", "            <ssd:ParameterValues>",
           f'              <ssv:ParameterSet version="1.0" name={quoteattr(name)}>', "                <ssv:Parameters>"]
    for k, v in values.items():
        typ = "Integer" if isinstance(v, int) and not isinstance(v, bool) else "Real"
        val = str(v) if typ == "Integer" else _num(v)
        out.append(f'                  <ssv:Parameter name={quoteattr(k)}><ssv:{typ} value="{val}"/></ssv:Parameter>')
    return out + ["                </ssv:Parameters>", "              </ssv:ParameterSet>",
                  "            </ssd:ParameterValues>", "          </ssd:ParameterBinding>"]


def system_structure(f: Flight, plant_source: str, controller_source: str) -> str:
    """The SystemStructure.ssd text."""
    conn = {PLANT: [], CONTROLLER: []}
    for a, an, b, bn in f.connections:
        conn[a].append((an, "output"))
        conn[b].append((bn, "input"))
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<ssd:SystemStructureDescription {SSD_NS} version="1.0" name="TailSitterClosedLoop">',
             f'  <ssd:System name="TailSitterClosedLoop" description={quoteattr(f"TailSitter flown by its reference controller: {f.name}")}>',
             "    <ssd:Elements>"]
    for elem, source, params in ((PLANT, plant_source, f.plant), (CONTROLLER, controller_source, f.controller)):
        lines.append(f'      <ssd:Component name="{elem}" type="application/x-fmu-sharedlibrary" source={quoteattr(source)}>')
        lines.append("        <ssd:Connectors>")
        for n, kind in conn[elem]:
            lines.append(f'          <ssd:Connector name="{n}" kind="{kind}"><ssc:Real/></ssd:Connector>')
        lines += ["        </ssd:Connectors>", "        <ssd:ParameterBindings>", *_ssv(f.name, params),
                  "        </ssd:ParameterBindings>", "      </ssd:Component>"]
    lines += ["    </ssd:Elements>", "    <ssd:Connections>"]
    for a, an, b, bn in f.connections:
        lines.append(f'      <ssd:Connection startElement="{a}" startConnector="{an}" endElement="{b}" endConnector="{bn}"/>')
    lines += ["    </ssd:Connections>", "  </ssd:System>",
              f'  <ssd:DefaultExperiment startTime="{_num(f.start)}" stopTime="{_num(f.stop)}">',
              "    <ssd:Annotations>", '      <ssc:Annotation type="com.opensimulationplatform">',
              f'        <osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="{_num(f.step)}"/></osp:Algorithm>',
              "      </ssc:Annotation>", "    </ssd:Annotations>", "  </ssd:DefaultExperiment>",
              "</ssd:SystemStructureDescription>", ""]
    return "\n".join(lines)


def osp_structure(f: Flight, plant_source: str, controller_source: str) -> str:
    """The OspSystemStructure.xml text (libcosim's format, version 0.1)."""
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             '<OspSystemStructure xmlns="http://opensimulationplatform.com/MSMI/OSPSystemStructure" version="0.1">',
             f"  <StartTime>{_num(f.start)}</StartTime>", f"  <BaseStepSize>{_num(f.step)}</BaseStepSize>",
             "  <Algorithm>fixedStep</Algorithm>", "  <Simulators>"]
    for elem, source, params in ((PLANT, plant_source, f.plant), (CONTROLLER, controller_source, f.controller)):
        lines += [f'    <Simulator name="{elem}" source={quoteattr(source)} stepSize="{_num(f.step)}">', "      <InitialValues>"]
        for k, v in params.items():
            typ = "Integer" if isinstance(v, int) and not isinstance(v, bool) else "Real"
            val = str(v) if typ == "Integer" else _num(v)
            lines.append(f'        <InitialValue variable={quoteattr(k)}><{typ} value="{val}"/></InitialValue>')
        lines += ["      </InitialValues>", "    </Simulator>"]
    lines += ["  </Simulators>", "  <Connections>"]
    for a, an, b, bn in f.connections:
        lines += ["    <VariableConnection>", f'      <Variable simulator="{a}" name="{an}"/>',
                  f'      <Variable simulator="{b}" name="{bn}"/>', "    </VariableConnection>"]
    lines += ["  </Connections>", "</OspSystemStructure>", ""]
    return "\n".join(lines)


def _atomic(out: Path, write, *fmus: Path) -> Path:
    for p in fmus:
        if not p.is_file():
            raise FileNotFoundError(f"{p}: no such FMU")
    atomic_write(out, write)
    return out


def write_ssp(out: str | Path, plant_fmu: str | Path, controller_fmu: str | Path, profile: int = 1) -> Path:
    """An SSP 1.0 archive with both FMUs inside and the flight of ``profile``."""
    plant_fmu, controller_fmu = Path(plant_fmu), Path(controller_fmu)
    f = flight(controller_fmu, profile)
    ssd = system_structure(f, f"resources/{plant_fmu.name}", f"resources/{controller_fmu.name}")

    def write(tmp: Path) -> None:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("SystemStructure.ssd", ssd)
            z.write(plant_fmu, f"resources/{plant_fmu.name}")
            z.write(controller_fmu, f"resources/{controller_fmu.name}")

    return _atomic(Path(out), write, plant_fmu, controller_fmu)


def write_osp(out: str | Path, plant_fmu: str | Path, controller_fmu: str | Path, profile: int = 1) -> Path:
    """OspSystemStructure.xml naming the FMUs by their paths relative to its own directory."""
    out = Path(out)
    f = flight(controller_fmu, profile)
    rel = [Path(os.path.relpath(Path(p).resolve(), out.parent.resolve())).as_posix()
           for p in (plant_fmu, controller_fmu)]
    text = osp_structure(f, *rel)
    return _atomic(out, lambda tmp: tmp.write_text(text), Path(plant_fmu), Path(controller_fmu))
