"""The README's tables are the variable table's: a drift between them fails here."""

from __future__ import annotations

import re
from pathlib import Path

from tailsitter_fmu.variables import BY_NAME, INPUTS, OUTPUTS, VARIABLES, VEHICLE_PARAMETERS

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()


def table_rows() -> dict[str, list[str]]:
    rows = {}
    for line in README.splitlines():
        m = re.match(r"^\| `([^`]+)` \|(.*)\|$", line)
        if m:
            rows[m.group(1)] = [c.strip() for c in m.group(2).split("|")]
    return rows


def test_readme_parameter_table_matches_the_fmu_defaults() -> None:
    rows = table_rows()
    for name in VEHICLE_PARAMETERS:
        assert name in rows, f"README lacks the parameter {name}"
        default, unit = rows[name][0], rows[name][1]
        assert float(default) == float(f"{BY_NAME[name].start:.6g}"), name
        assert unit == BY_NAME[name].unit, name


def test_readme_lists_every_parameter_beyond_the_paper_with_its_default() -> None:
    rows = table_rows()
    for v in VARIABLES:
        if v.group in ("actuator", "sensor", "ground"):
            assert v.name in rows, f"README lacks the parameter {v.name}"
            assert float(rows[v.name][0]) == float(f"{v.start:.6g}"), v.name
            assert rows[v.name][1] == (v.unit or "-"), v.name


def test_readme_interface_table_lists_every_input_and_output() -> None:
    rows = table_rows()
    for name in INPUTS + OUTPUTS:
        assert name in rows and rows[name][0] == BY_NAME[name].causality, name
        assert rows[name][1] == BY_NAME[name].unit, name


def test_readme_starts_with_the_two_commands() -> None:
    block = README.split("```")[1]
    cmds = [ln.split("#")[0].strip() for ln in block.splitlines() if ln.strip() and not ln.startswith("bash\n")]
    cmds = [c for c in cmds if c and c != "bash"]
    assert cmds == ["bash scripts/demo.sh", "bash scripts/test.sh"]
    for c in cmds:
        assert (ROOT / c.split()[1]).is_file()
    ci = (ROOT / ".ci" / "run").read_text()
    assert "bash scripts/test.sh" in ci
