"""The SITL builds a test needs (tests/sitl_support.py ``require``, the requires_ardupilot and requires_px4
markers): without one, the test is skipped with one reason that says how to provide it; with
$TAILSITTER_REQUIRE_SITL=1 (CI, .ci/run) that is a failure; a build the user pointed at but which is not
usable is a failure too, naming what is wrong."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

import sitl_support
from sitl_support import COMPONENTS, REQUIRE_ENV, require

SKIP = pytest.skip.Exception
FAIL = pytest.fail.Exception


@pytest.fixture
def component(monkeypatch: pytest.MonkeyPatch, tmp_path: Path):  # type: ignore[no-untyped-def]
    """A stand-in component "ardupilot" whose presence the test sets: (set(configured, binary))."""
    state: dict[str, object] = {"configured": False, "binary": None}

    def find() -> Path:
        if state["binary"] is None:
            raise FileNotFoundError("$TAILSITTER_ARDUPLANE = '/nowhere': no such file")
        return Path(str(state["binary"]))

    fake = dataclasses.replace(COMPONENTS["ardupilot"], configured=lambda: bool(state["configured"]), find=find)
    monkeypatch.setitem(COMPONENTS, "ardupilot", fake)
    monkeypatch.delenv(REQUIRE_ENV, raising=False)
    sitl_support._look.cache_clear()
    yield state
    sitl_support._look.cache_clear()


def test_a_missing_build_skips_saying_how_to_provide_it(component) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(SKIP) as e:
        require("ardupilot")
    why = str(e.value)
    for words in ("needs the ArduPlane SITL binary, which is not here", "--ardupilot PATH", "$TAILSITTER_ARDUPLANE",
                  "git clone --recurse-submodules -b Plane-4.5.7 https://github.com/ArduPilot/ardupilot.git",
                  "./waf configure --board sitl", "./waf plane", REQUIRE_ENV):
        assert words in why, why
    assert "\n" not in why


@pytest.mark.parametrize("value", ["1", "yes"])
def test_ci_makes_a_missing_build_a_failure(component, monkeypatch: pytest.MonkeyPatch, value: str) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setenv(REQUIRE_ENV, value)
    with pytest.raises(FAIL, match=rf"needs the ArduPlane SITL binary.*\({REQUIRE_ENV}=1: required here\)"):
        require("ardupilot")


def test_a_build_pointed_at_but_unusable_fails_naming_it(component) -> None:  # type: ignore[no-untyped-def]
    component["configured"] = True
    with pytest.raises(FAIL, match="the ArduPlane SITL binary given is not usable: .*'/nowhere': no such file"):
        require("ardupilot")


def test_a_build_that_is_there_is_used(component, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    component.update(configured=True, binary=tmp_path / "arduplane")
    assert require("ardupilot") == tmp_path / "arduplane"


def test_px4_is_asked_for_the_same_way(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.delenv(REQUIRE_ENV, raising=False)   # (CI sets it: here the skip itself is under test)
    monkeypatch.setenv("TAILSITTER_PX4", str(tmp_path / "nope"))
    sitl_support._look.cache_clear()
    try:
        with pytest.raises(FAIL, match="the PX4 SITL binary given is not usable"):
            require("px4")
        monkeypatch.delenv("TAILSITTER_PX4")
        monkeypatch.setattr("tailsitter_fmu.sitl.px4.SHARED_BUILD", tmp_path / "absent" / "px4")
        sitl_support._look.cache_clear()
        with pytest.raises(SKIP, match=r"needs the PX4 SITL binary.*--px4 PATH or \$TAILSITTER_PX4"):
            require("px4")
    finally:
        sitl_support._look.cache_clear()


def test_the_ardupilot_search_is_the_library_s(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """What the tests look for is what ``tailsitter-fmu sitl ardupilot`` finds: $TAILSITTER_ARDUPLANE (a binary
    or an ArduPilot checkout with build/sitl/bin/arduplane), arduplane on PATH, the shared build beside the
    checkout."""
    b = tmp_path / "ardupilot" / "build" / "sitl" / "bin" / "arduplane"
    b.parent.mkdir(parents=True)
    b.write_text("#!/bin/sh\n")
    b.chmod(0o755)
    monkeypatch.setenv("TAILSITTER_ARDUPLANE", str(tmp_path / "ardupilot"))
    sitl_support._look.cache_clear()
    try:
        assert require("ardupilot") == b.resolve()
    finally:
        sitl_support._look.cache_clear()
