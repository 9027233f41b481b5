"""documentation/index.html of the TailSitter and TailSitterController FMUs."""

from __future__ import annotations

import html

from .spec import ModelSpec


def _rows(spec: ModelSpec) -> str:
    return "\n".join(
        f"<tr><td><code>{html.escape(v.name)}</code></td><td>{v.vr}</td><td>{v.causality}</td>"
        f"<td>{html.escape(v.unit)}</td><td>{'' if v.start is None else html.escape(repr(v.start))}</td>"
        f"<td>{html.escape(v.description)}</td></tr>" for v in spec.variables)


def tailsitter_documentation(spec: ModelSpec, fmi_version: int) -> str:
    rows = _rows(spec)
    api = "fmi2SetupExperiment" if fmi_version == 2 else "fmi3EnterInitializationMode"
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{spec.name} FMU</title>
<style>body{{font-family:sans-serif;max-width:70em;margin:auto}}td,th{{border-bottom:1px solid #ccc;padding:2px 6px}}</style>
</head><body>
<h1>{spec.name} {spec.version}</h1>
<p>The phi-theory flight-dynamics model of a twin-propeller tail sitter (Lustosa, Defay, Moschetta,
"Global Singularity-Free Aerodynamic Model for Algorithmic Flight Control of Tail Sitters", JGCD 42(2), 2019),
as an FMI {fmi_version}.0 FMU. Default vehicle: the ISAE-SUPAERO MAVion.</p>
<p>Frames: body b1 nose/thrust axis, b2 right wing, b3 belly; local frame NED; quaternion body-to-NED.
Propellers: omega1 &lt; 0 (left), omega2 &gt; 0 (right) in normal flight. Interfaces: Co-Simulation and
Model Exchange ({len(spec.states)} continuous states, no events), directional derivatives by complex-step differentiation. Elevons: positive delta is
trailing edge down (nose-down moment). Solver: adaptive Dormand-Prince 5(4) honouring the tolerance of
{api} (default parameter <code>default_tolerance</code>), or fixed-step RK4 (<code>solver = 1</code>).</p>
<table><tr><th>name</th><th>vr</th><th>causality</th><th>unit</th><th>default</th><th>description</th></tr>
{rows}
</table></body></html>
"""


def controller_documentation(spec: ModelSpec, fmi_version: int) -> str:
    rows = _rows(spec)
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{spec.name} FMU</title>
<style>body{{font-family:sans-serif;max-width:70em;margin:auto}}td,th{{border-bottom:1px solid #ccc;padding:2px 6px}}</style>
</head><body>
<h1>{spec.name} {spec.version}</h1>
<p>The reference flight controller of the TailSitter FMU as an FMI {fmi_version}.0 Co-Simulation FMU: a
gain-scheduled LQR over the whole envelope, hover to cruise, designed on linearisations of the TailSitter FMU,
with a force-trim feedforward, a wind estimate from ground velocity and air data, conditional integration of the
position error and the weathervane heading law.</p>
<p>Connect each TailSitter output to the controller input of the same name (pos_*, u, v, w, p, q, r, quat_*,
airspeed, alpha, beta) and each controller output omega1, omega2, delta1, delta2 to the TailSitter input of the
same name. The law samples its inputs at the start of every communication step and holds its commands over the
step (no direct feedthrough). The reference is a built-in profile (<code>profile</code> = k, the k-th profile of
<code>resources/controller.dat</code>; the default file holds 1 transition, 2 hover, 3 turn, 4 deadstick) or the
<code>cmd_*</code> inputs (<code>profile</code> = 0). The design, the limits and the profiles are in
<code>resources/controller.dat</code> (format: docs/controller_fmu.md of tailsitter_fmu); re-design for another
vehicle with <code>tailsitter-fmu controller --params vehicle.toml --out MyController.fmu</code>.</p>
<table><tr><th>name</th><th>vr</th><th>causality</th><th>unit</th><th>default</th><th>description</th></tr>
{rows}
</table></body></html>
"""
