"""The defaults still reproduce the paper's model bit for bit: the FMU of the working tree, with the
features beyond the paper off (their defaults), gives exactly the figures of the FMU before them
(tests/golden/paper_model.json, made by tests/golden/paper_model.py from commit 5a319be): every output
and state derivative of hover / tumble / windy flights with DOPRI5 and RK4 in Co-Simulation, the Model
Exchange derivatives, outputs and directional derivatives along them, and a Model Exchange flight
integrated by FMPy's forward Euler."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent / "golden"))
import paper_model  # noqa: E402

GOLDEN = json.loads(paper_model.GOLDEN.read_text())


@pytest.fixture(scope="module")
def figures(fmu_path: Path) -> dict[str, object]:
    return paper_model.measure(fmu_path, GOLDEN["columns"])


COLUMNS = {"cs": GOLDEN["columns"]["cs"], "me": GOLDEN["columns"]["me_outputs"]}


@pytest.mark.parametrize("key", [k for k in GOLDEN if "/" in k])
def test_bit_for_bit(figures: dict[str, object], key: str) -> None:
    want, got = GOLDEN[key], figures[key]
    assert got["shape"] == want["shape"], key
    if "last_row" in want:
        a = np.array([float.fromhex(v) for v in want["last_row"]])
        b = np.array([float.fromhex(v) for v in got["last_row"]])
        names = COLUMNS["cs"] if key.startswith("cs/") else COLUMNS["me"] if key.endswith("outputs") else None
        bad = [(names[i] if names else i, a[i], b[i]) for i in np.flatnonzero(a.view(np.int64) != b.view(np.int64))]
        assert not bad, f"{key}: last row differs (column, reference, now): {bad[:6]}"
    assert got["sha256"] == want["sha256"], f"{key}: same last row, but the table differs somewhere before it"


def test_the_comparison_sees_a_difference(fmu_path: Path, figures: dict[str, object]) -> None:
    """Negative control: one ulp more mass changes the figures of every manoeuvring flight."""
    from tailsitter_fmu.parameters import default_parameters

    m = default_parameters()["mass"]
    other = paper_model.measure(fmu_path, GOLDEN["columns"], extra={"mass": float(np.nextafter(m, 1.0))})
    keys = [k for k in GOLDEN if "/" in k and ("tumble" in k or "windy" in k)]
    assert len(keys) == 12
    assert all(other[k]["sha256"] != figures[k]["sha256"] for k in keys)
