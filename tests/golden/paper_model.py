"""The paper's model, bit for bit: the reference figures of the FMU before issue 15b's features
(actuator dynamics, sensor outputs, ground contact), and the code that measures them on any FMU.

``python tests/golden/paper_model.py --commit 5a319be`` checks that commit out in a temporary git
worktree (outside this tree), builds its FMI 2.0 FMU for this machine (x86_64-linux) with its own
build.py, flies the cases below through it and writes ``tests/golden/paper_model.json``;
``--fmu PATH`` measures a given FMU instead.  ``tests/test_paper_model_bitwise.py`` measures the
FMU of the working tree (its new features off: the defaults) the same way and requires every
figure to be equal bit for bit.

What is measured, for the flights of tests/flight_cases.py (hover, tumble, windy: 2 s at 0.01 s,
constant inputs as start values), with FMPy's FMU2Slave / FMU2Model directly (nothing of the
package, so that old and new FMUs are driven alike):

* Co-Simulation, adaptive DOPRI5 (solver = 0) and fixed-step RK4 (solver = 1): every output and
  every state derivative of the reference FMU at every communication point;
* Model Exchange at 21 states of each DOPRI5 flight (every 0.1 s): fmi2GetDerivatives of the paper's
  13 states, every output, and the directional derivatives (full Jacobian of the 13 state
  derivatives and the non-state outputs with respect to the 13 states and the 7 inputs);
* Model Exchange integrated by FMPy's forward Euler (1 ms): the 13 states at every 0.01 s.

A table of figures is stored as its SHA-256 (of the little-endian float64 bytes, row-major, in the
stored column order) with its last row in exact hexadecimal (``float.hex``) for diagnosis.  The
figures come from the x86_64-linux binary (gcc and glibc's libm of Debian 12); another C library
may round its sin/atan2 differently in the last bit.
"""

from __future__ import annotations

import argparse
import ctypes
import hashlib
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
GOLDEN = HERE / "paper_model.json"
sys.path[:0] = [str(HERE.parent), str(ROOT)]
from flight_cases import CASES, STEP, STOP  # noqa: E402

PAPER_STATES = ("pos_n", "pos_e", "pos_d", "u", "v", "w", "p", "q", "r", "quat_w", "quat_x", "quat_y", "quat_z")
PAPER_INPUTS = ("omega1", "omega2", "delta1", "delta2", "wind_n", "wind_e", "wind_d")
ME_SAMPLE_EVERY = 10  # communication points between ME samples (0.1 s)
EULER_STEP = 1e-3


def digest(table: np.ndarray, last_row: bool = True) -> dict[str, object]:
    a = np.ascontiguousarray(np.asarray(table, dtype="<f8"))
    d: dict[str, object] = {"sha256": hashlib.sha256(a.tobytes()).hexdigest(), "shape": list(a.shape)}
    if last_row:
        d["last_row"] = [float(v).hex() for v in np.atleast_2d(a)[-1]]
    return d


class _Fmu:
    def __init__(self, path: Path):
        from fmpy import extract, read_model_description

        self.md = read_model_description(str(path))
        self.dir = extract(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.type = {v.name: v.type for v in self.md.modelVariables}
        self.states = [d.variable.derivative.name for d in self.md.derivatives]

    def close(self) -> None:
        import shutil

        shutil.rmtree(self.dir, ignore_errors=True)

    def init(self, inst, start: dict[str, float], solver: int | None = None) -> None:
        inst.instantiate()
        inst.setupExperiment()
        inst.enterInitializationMode()
        reals = {k: v for k, v in start.items() if self.type[k] == "Real"}
        inst.setReal([self.vr[k] for k in reals], list(reals.values()))
        if solver is not None:
            inst.setInteger([self.vr["solver"]], [solver])
        inst.exitInitializationMode()


def measure(fmu_path: Path, columns: dict[str, list[str]] | None = None,
            extra: dict[str, float] | None = None) -> dict[str, object]:
    """Every figure of the module doc for the FMU at ``fmu_path``.  ``columns`` (from the golden
    file) fixes the outputs compared; by default, every output and state derivative of this FMU.
    ``extra``: start values set in every case as well (a negative control)."""
    from fmpy import simulate_fmu
    from fmpy.fmi2 import FMU2Model, FMU2Slave

    f = _Fmu(fmu_path)
    try:
        if columns is None:
            outputs = [v.name for v in f.md.modelVariables if v.causality == "output"]
            ders = [f"der({s})" for s in PAPER_STATES]
            non_state = [o for o in outputs if o not in PAPER_STATES]
            columns = {"cs": outputs + ders, "me_outputs": outputs, "jac_unknowns": ders + non_state}
        cs_cols, me_out, jac_u = columns["cs"], columns["me_outputs"], columns["jac_unknowns"]
        out: dict[str, object] = {"columns": columns}
        n = int(round(STOP / STEP))
        for case, start in CASES.items():
            start = {**start, **(extra or {})}
            for solver in (0, 1):
                s = FMU2Slave(guid=f.md.guid, unzipDirectory=f.dir, modelIdentifier=f.md.coSimulation.modelIdentifier,
                              instanceName="golden")
                f.init(s, start, solver)
                rows = []
                vrs = [f.vr[c] for c in cs_cols]
                for k in range(n + 1):
                    rows.append(s.getReal(vrs))
                    if k < n:
                        s.doStep(k * STEP, STEP)
                s.terminate()
                s.freeInstance()
                traj = np.array(rows)
                out[f"cs/{case}/solver{solver}"] = digest(traj)
                if solver == 0:
                    samples = traj[::ME_SAMPLE_EVERY, [cs_cols.index(x) for x in PAPER_STATES]]
            m = FMU2Model(guid=f.md.guid, unzipDirectory=f.dir, modelIdentifier=f.md.modelExchange.modelIdentifier,
                          instanceName="golden-me")
            f.init(m, start)
            m.newDiscreteStates()
            m.enterContinuousTimeMode()
            nx = len(f.states)
            x = (ctypes.c_double * nx)()
            m.getContinuousStates(x, nx)
            x0 = np.array(x[:])
            idx = [f.states.index(s) for s in PAPER_STATES]
            knowns = [f.vr[k] for k in (*PAPER_STATES, *PAPER_INPUTS)]
            unknowns = [f.vr[u] for u in jac_u]
            der_rows, out_rows, jac_rows = [], [], []
            for xs in samples:
                xx = x0.copy()
                xx[idx] = xs
                m.setContinuousStates((ctypes.c_double * nx)(*xx), nx)
                dx = (ctypes.c_double * nx)()
                m.getDerivatives(dx, nx)
                der_rows.append(np.array(dx[:])[idx])
                out_rows.append(m.getReal([f.vr[o] for o in me_out]))
                J = [m.getDirectionalDerivative(unknowns, [kv], [1.0]) for kv in knowns]
                jac_rows.append(np.array(J).T.ravel())
            m.terminate()
            m.freeInstance()
            out[f"me/{case}/derivatives"] = digest(np.array(der_rows))
            out[f"me/{case}/outputs"] = digest(np.array(out_rows))
            out[f"me/{case}/jacobian"] = digest(np.array(jac_rows), last_row=False)
            r = simulate_fmu(str(fmu_path), fmi_type="ModelExchange", solver="Euler", step_size=EULER_STEP,
                             stop_time=STOP, output_interval=STEP, start_values=dict(start), output=list(PAPER_STATES))
            out[f"me-euler/{case}"] = digest(np.stack([r[s] for s in PAPER_STATES], axis=1))
        return out
    finally:
        f.close()


def build_commit(commit: str, work: Path) -> Path:
    """The FMI 2.0 FMU of ``commit`` for this machine, built in a temporary git worktree."""
    tree = work / "tree"
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree), commit], check=True,
                   capture_output=True)
    try:
        fmu = work / "dist" / "TailSitter.fmu"
        subprocess.run([sys.executable, "build.py", "--platforms", "linux64", "--fmi", "2", "--out", str(fmu)],
                       cwd=tree, check=True)
        return fmu
    finally:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tree)], check=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--commit", help="a commit of this repository whose FMU is the reference")
    src.add_argument("--fmu", type=Path, help="an FMI 2.0 FMU to measure")
    ap.add_argument("--out", type=Path, default=GOLDEN)
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        fmu = a.fmu if a.fmu else build_commit(a.commit, Path(tmp))
        figures = measure(fmu)
    commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", a.commit], capture_output=True, text=True,
                            check=True).stdout.strip() if a.commit else None
    doc = {"about": "figures of the paper's model (tests/golden/paper_model.py)", "commit": commit, **figures}
    a.out.write_text("{\n" + ",\n".join(f" {json.dumps(k)}: {json.dumps(v)}" for k, v in doc.items()) + "\n}\n")
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
