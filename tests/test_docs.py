"""The documents: the variable tables are the variable table's (docs/variables.md is generated from
tailsitter_fmu/variables.py, and says what the FMU's start values are), every link resolves, and the
README is a front page that starts with the two commands."""

from __future__ import annotations

import re
from pathlib import Path

from tailsitter_fmu.variables import BY_NAME, INPUTS, OUTPUTS, PROVENANCE, VARIABLES, VEHICLE_PARAMETERS

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()
VARIABLES_MD = ROOT / "docs" / "variables.md"
DOCUMENTS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")), ROOT / "viewer" / "README.md",
             ROOT / "bench" / "README.md"]
LINK = re.compile(r"!?\[(?:[^\]\\]|\\.)*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")


def table_rows(text: str) -> dict[str, list[str]]:
    rows = {}
    for line in text.splitlines():
        m = re.match(r"^\| `([^`]+)` \|(.*)\|$", line)
        if m:
            rows[m.group(1)] = [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", m.group(2))]
    return rows


def test_variables_doc_is_generated_from_the_variable_table() -> None:
    from fmubuild.variables_md import variables_markdown

    assert VARIABLES_MD.read_text() == variables_markdown(), \
        "docs/variables.md differs from tailsitter_fmu/variables.py: run `.venv/bin/python -m fmubuild.variables_md`"


def test_vehicle_parameter_table_matches_the_fmu_defaults() -> None:
    rows = table_rows(VARIABLES_MD.read_text())
    assert list(PROVENANCE) == list(VEHICLE_PARAMETERS)
    for name in VEHICLE_PARAMETERS:
        assert name in rows, f"docs/variables.md lacks the parameter {name}"
        default, unit, _, provenance = rows[name]
        assert float(default) == float(f"{BY_NAME[name].start:.6g}"), name
        assert unit == BY_NAME[name].unit and provenance == PROVENANCE[name], name


def test_every_parameter_beyond_the_paper_is_listed_with_its_default() -> None:
    rows = table_rows(VARIABLES_MD.read_text())
    for v in VARIABLES:
        if v.group in ("actuator", "sensor", "ground"):
            assert v.name in rows, f"docs/variables.md lacks the parameter {v.name}"
            assert float(rows[v.name][0]) == float(f"{v.start:.6g}"), v.name
            assert rows[v.name][1] == (v.unit or "-"), v.name


def test_interface_table_lists_every_input_and_output() -> None:
    rows = table_rows(VARIABLES_MD.read_text())
    for name in INPUTS + OUTPUTS:
        assert name in rows and rows[name][0] == BY_NAME[name].causality, name
        assert rows[name][1] == BY_NAME[name].unit, name
    every = {v.name for v in VARIABLES}
    assert every <= set(rows), every - set(rows)


def test_the_generator_escapes_cell_separators() -> None:
    """A "|" in a description (|omega_i| <= omega_max) must not split the markdown table's cell."""
    text = VARIABLES_MD.read_text()
    line = next(ln for ln in text.splitlines() if ln.startswith("| `omega_max` |"))
    assert "\\|omega_i\\|" in line and len(re.split(r"(?<!\\)\|", line)) == 7


def _anchors(md: Path) -> set[str]:
    """GitHub's anchors of a markdown file's headings."""
    out = set()
    for line in md.read_text().splitlines():
        m = re.match(r"^#{1,6}\s+(.*)$", line)
        if m:
            slug = re.sub(r"[^\w\- ]", "", m.group(1).strip().lower().replace("`", "")).replace(" ", "-")
            out.add(slug)
    return out


def test_every_link_of_the_documents_resolves() -> None:
    bad = []
    for doc in DOCUMENTS:
        text = re.sub(r"```.*?```", "", doc.read_text(), flags=re.S)   # not inside code blocks
        for target in LINK.findall(text):
            if re.match(r"^[a-z]+://|^mailto:", target):
                continue
            path, _, anchor = target.partition("#")
            dest = (doc.parent / path).resolve() if path else doc
            if not dest.exists():
                bad.append(f"{doc.relative_to(ROOT)}: {target} (no such file)")
            elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
                bad.append(f"{doc.relative_to(ROOT)}: {target} (no such heading)")
    assert not bad, "\n".join(bad)


def test_the_link_check_sees_a_broken_link(tmp_path: Path) -> None:
    (tmp_path / "a.md").write_text("# Top\n\n[ok](b.md#part) [gone](nope.md) ![pic](img.png) [bad](b.md#none)\n")
    (tmp_path / "b.md").write_text("## The `part`\n")
    found = LINK.findall((tmp_path / "a.md").read_text())
    assert found == ["b.md#part", "nope.md", "img.png", "b.md#none"]
    assert _anchors(tmp_path / "b.md") == {"the-part"}


def test_readme_starts_with_the_two_commands() -> None:
    block = README.split("```")[1]
    cmds = [ln.split("#")[0].strip() for ln in block.splitlines() if ln.strip() and not ln.startswith("bash\n")]
    cmds = [c for c in cmds if c and c != "bash"]
    assert cmds == ["bash scripts/demo.sh", "bash scripts/test.sh"]
    assert README.index("```") < README.index("\n## ")   # at the very top, before any section
    for c in cmds:
        assert (ROOT / c.split()[1]).is_file()
    ci = (ROOT / ".ci" / "run").read_text()
    assert "bash scripts/test.sh" in ci


def test_readme_is_a_front_page() -> None:
    """Short (no tables of variables: those are in docs/variables.md), with the picture of the viewer,
    the sections the other guides hang from, and a way on to every document of docs/."""
    lines = README.splitlines()
    assert len(lines) <= 120, f"README.md has {len(lines)} lines: keep the front page short"
    assert not any(f"| `{n}` |" in README for n in ("mass", "omega1", "pos_n", "tau_omega"))
    sections = [ln for ln in lines if ln.startswith("## ")]
    for s in ("## What it is", "## What it drops into", "## Flying ArduPilot or PX4 against it (SITL)", "## Your own vehicle",
              "## Where to read on"):
        assert s in sections, s
    linked = {(ROOT / t.partition("#")[0]).resolve() for t in LINK.findall(README) if not re.match(r"^[a-z]+://", t)}
    for doc in sorted((ROOT / "docs").glob("*.md")):
        assert doc.resolve() in linked, f"README.md does not lead to {doc.relative_to(ROOT)}"


def test_readme_picture_is_a_screenshot_of_the_viewer() -> None:
    import numpy as np
    from PIL import Image

    pics = [t for t in LINK.findall(README) if t.endswith(".png")]
    assert pics == ["docs/viewer-transition.png"]
    path = ROOT / pics[0]
    assert path.stat().st_size < 400_000, "keep the committed picture small"
    img = np.asarray(Image.open(path).convert("RGB")).astype(int)
    assert img.shape == (800, 1280, 3)   # scripts/viewer_screenshot.py's page
    sky, ground = img[40:120, 400:700].reshape(-1, 3).mean(axis=0), img[300:360, 560:700].reshape(-1, 3).mean(axis=0)
    assert sky[2] > sky[0] + 30, f"no blue sky at the top of the 3D view ({sky})"
    assert ground[0] > ground[2] + 10, f"no ground under the horizon ({ground})"
    dock = img[560:800, 0:950]
    assert (np.abs(dock - [31, 119, 180]).max(axis=2) < 40).sum() > 500, "no plotted curves (the first series' blue)"
