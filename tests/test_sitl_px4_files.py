"""The PX4 SITL bridge's files: the MAVion's PX4 parameters and mixer, QGroundControl plans and what PX4
would refuse in a mission, PX4 parameter files checked against the build's own metadata, the [sensors]
settings, the geomagnetic field against NCEI's published test values of WMM2025."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from tailsitter_fmu.flight.settings import ScenarioError
from tailsitter_fmu.sitl import mission, px4_params
from tailsitter_fmu.sitl.environment import parse_environment
from tailsitter_fmu.sitl.flight import data_file
from tailsitter_fmu.sitl.geomagnetic import field
from tailsitter_fmu.sitl.mixer import MixerError, load_px4_mixer, parse_px4_mixer
from tailsitter_fmu.sitl.px4 import SHARED_BUILD

ROMFS = SHARED_BUILD / "etc"


def test_the_mavion_s_px4_mixer_matches_its_parameter_file() -> None:
    """Output n of HIL_ACTUATOR_CONTROLS is PWM_MAIN_FUNCn: motors 101/102 (CA_ROTOR0 left, 1 right), servos
    201/202 (CA_SV_CS0 left elevon, CS1 right); PX4's positive servo command raises the trailing edge."""
    m = load_px4_mixer()
    p = px4_params.load([data_file("mavion-px4.params")])
    funcs = {c.name: int(p[f"PWM_MAIN_FUNC{c.servo}"]) for c in m.channels}
    assert funcs == {"omega1": 101, "omega2": 102, "delta1": 201, "delta2": 202}
    assert p["CA_ROTOR0_PY"] < 0 < p["CA_ROTOR1_PY"]            # rotor 0 (Motor 1) is the left propeller
    assert p["CA_SV_CS0_TYPE"] == 5 and p["CA_SV_CS1_TYPE"] == 6  # left, right elevon
    o1, o2, d1, d2 = m.channels
    assert (o1.value(1.0), o2.value(1.0)) == (-850.0, 850.0)    # omega1 < 0 about the nose
    assert (d1.value(1.0), d2.value(-1.0)) == (-0.5, 0.5)       # trailing edge up: the model's delta < 0
    assert p["THR_MDL_FAC"] == 1.0                               # thrust kf w^2, w linear in the command


@pytest.mark.parametrize("text, words", [
    ("[omega1]\noutput = 1\nomega_at_max = 850.0\ndirection = -1\n", "no [omega2] table"),
    ("[omega3]\noutput = 1\n", "unknown output 'omega3'"),
    ("[omega1]\noutput = 17\nomega_at_max = 850.0\ndirection = -1\n", "output = 17 must be a PX4 output 1..16"),
    ("[omega1]\noutput = 1\nomega_at_max = 850.0\ndirection = -1\npwm_min = 1000\n", "unknown key 'pwm_min'"),
    ("[delta1]\noutput = 5\ndeflection = 3.0\nsign = -1\n", "deflection = 3 rad must be > 0 and at most pi/2"),
])
def test_bad_px4_mixers_are_refused_naming_the_key(text: str, words: str) -> None:
    import tomllib

    base = tomllib.loads((Path(data_file("mavion-px4-mixer.toml"))).read_text())
    data = dict(base)
    for k, v in tomllib.loads(text).items():
        if k in data:
            data[k] = v
        elif k.startswith("omega3"):
            data[k] = v
    if "no [omega2]" in words:
        del data["omega2"]
    with pytest.raises(MixerError, match=words.replace("[", r"\[").replace("]", r"\]").replace("(", r"\(")
                       .replace(")", r"\)").replace(".", r"\.")):
        parse_px4_mixer(data, "m.toml")
    twice = dict(base)
    twice["delta2"] = dict(base["delta2"], output=5)
    with pytest.raises(MixerError, match="delta1 and delta2 both read output 5"):
        parse_px4_mixer(twice, "m.toml")


def test_the_shipped_plan_is_a_vtol_circuit_px4_takes() -> None:
    items = mission.load(None, "circuit.plan")
    up = mission.check_px4(items, "circuit.plan")
    assert [it.command for it in up] == [84, 16, 16, 85] and [it.seq for it in up] == [0, 1, 2, 3]
    assert items[0].lat == pytest.approx(43.565) and items[0].alt == pytest.approx(150.0)   # the planned home
    assert math.isnan(up[0].param4)        # a plan's null: PX4's default (heading towards the item)


def _plan(items: list, home=(43.565, 1.475, 150.0)) -> str:  # type: ignore[no-untyped-def]
    return json.dumps({"fileType": "Plan", "mission": {"plannedHomePosition": list(home), "items": items}})


def _item(cmd: int = 16, frame: int = 3, params=None) -> dict:  # type: ignore[no-untyped-def]
    return {"type": "SimpleItem", "command": cmd, "frame": frame,
            "params": params if params is not None else [0, 0, 0, None, 43.566, 1.476, 20]}


@pytest.mark.parametrize("text, words", [
    ("{", "not a QGroundControl plan (JSON"),
    (json.dumps({"fileType": "Mission"}), 'no "fileType": "Plan"'),
    (_plan([_item(), {"type": "ComplexItem", "complexItemType": "survey"}]), "mission item 2 is a 'ComplexItem'"),
    (_plan([_item(params=[0, 0, 0])]), "mission item 1: params must be seven numbers"),
    (_plan([_item(params=[0, 0, 0, 0, 43.5, 1.4, "high"])]), "mission item 1 params[6] = 'high' is not a finite"),
    (_plan([_item(cmd=99999)]), "mission item 1: unknown MAVLink command 99999"),
    (_plan([_item(params=[0, 0, 0, 0, 95.0, 1.4, 20])]), "mission item 1: latitude 95, longitude 1.4"),
    (_plan([_item()], home=[43.5, 1.4]), "plannedHomePosition must be [latitude, longitude, altitude]"),
])
def test_bad_plans_are_refused_naming_the_item(tmp_path: Path, text: str, words: str) -> None:
    p = tmp_path / "m.plan"
    p.write_text(text)
    with pytest.raises(mission.MissionError) as e:
        mission.load(p)
    assert words in str(e.value) and str(p) in str(e.value)


def test_what_px4_would_refuse_in_a_mission_is_refused_before_it_starts() -> None:
    land = _item(85, params=[0, 0, 0, None, 43.565, 1.475, 0])
    cases = [
        ([_item(84), _item(16)], "no landing item"),
        ([_item(84), _item(3000, frame=3, params=[4, 0, 0, 0, 0, 0, 0]), land], "item 2 (MAV_CMD_DO_VTOL_TRANSITION) is in "
         "frame 3: PX4 takes a command without a position in frame 2"),
        ([_item(84, frame=10), land], "item 1 (MAV_CMD_NAV_VTOL_TAKEOFF) is in frame 10"),
    ]
    for items, words in cases:
        with pytest.raises(mission.MissionError, match=words.replace("(", r"\(").replace(")", r"\)")):
            mission.check_px4(mission.parse_plan(_plan(items)), "m.plan")
    ok = mission.check_px4(mission.parse_plan(_plan([_item(84), _item(3000, frame=2, params=[3, 0, 0, 0, 0, 0, 0]),
                                                     land])), "m.plan")
    assert [it.command for it in ok] == [84, 3000, 85]
    wpl = mission.check_px4(mission.load(data_file("circuit.waypoints")), "circuit.waypoints")   # ArduPilot's file
    assert [it.command for it in wpl] == [84, 16, 16, 16, 85]


def test_px4_parameter_files_in_both_formats_merge_a_later_value_winning(tmp_path: Path) -> None:
    a = tmp_path / "a.params"
    a.write_text("# comment\nMPC_THR_HOVER 0.7\nCA_ROTOR_COUNT 2   # two rotors\n")
    b = tmp_path / "b.params"   # QGroundControl's saved parameters
    b.write_text("# Onboard parameters for Vehicle 1\n#\n# Vehicle-Id Component-Id Name Value Type\n"
                 "1\t1\tMPC_THR_HOVER\t0.650000\t9\n1\t1\tVT_B_TRANS_DUR\t4\t9\n")
    p = px4_params.load([a, b])
    assert p == {"MPC_THR_HOVER": 0.65, "CA_ROTOR_COUNT": 2.0, "VT_B_TRANS_DUR": 4.0}


@pytest.mark.parametrize("text, words", [
    ("MPC_THR_HOVER\n", ":1: 'MPC_THR_HOVER' is not NAME VALUE"),
    ("mpc_thr_hover 0.5\n", ":1: 'mpc_thr_hover' is not a PX4 parameter name"),
    ("MPC_THR_HOVER half\n", ":1: MPC_THR_HOVER = 'half' is not a number"),
    ("A B C\nMPC_THR_HOVER nan\n", ":1: 'A B C' is not NAME VALUE"),
    ("MPC_THR_HOVER inf\n", ":1: MPC_THR_HOVER = inf is not finite"),
])
def test_bad_px4_parameter_files_are_refused_naming_the_line(tmp_path: Path, text: str, words: str) -> None:
    p = tmp_path / "bad.params"
    p.write_text(text)
    with pytest.raises(px4_params.Px4ParamsError) as e:
        px4_params.load([p])
    assert words in str(e.value)
    b = tmp_path / "binary.params"
    b.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(px4_params.Px4ParamsError, match="is not a text"):
        px4_params.load([b])


@pytest.mark.skipif(not (ROMFS / "extras" / "parameters.json.xz").is_file(), reason="needs the PX4 build's metadata "
                    "(../shared/px4/etc/extras)")
def test_parameters_are_checked_against_the_build_s_own_metadata() -> None:
    px4_params.check(px4_params.load([data_file("mavion-px4.params")]), ROMFS)   # the shipped file passes
    for params, words in (({"MPC_THR_HOVR": 0.7}, "PX4 has no parameter MPC_THR_HOVR (did you mean MPC_THR_HOVER?)"),
                          ({"CA_ROTOR_COUNT": 2.5}, "CA_ROTOR_COUNT = 2.5: PX4's CA_ROTOR_COUNT is an integer"),
                          ({"MPC_THR_HOVER": 0.95}, "MPC_THR_HOVER = 0.95 is outside PX4's range 0.1 to 0.8")):
        with pytest.raises(px4_params.Px4ParamsError, match=words.replace("(", r"\(").replace(")", r"\)")
                           .replace("?", r"\?")):
            px4_params.check(params, ROMFS)


def test_the_sensors_table_is_checked() -> None:
    e = parse_environment({"sensors": {"noise": False, "seed": 3, "gps_rate": 5.0}})
    assert e.has_sensors and not e.sensors.noise and e.sensors.gps_rate == 5.0
    for table, words in (({"gyro": 5.0}, "[sensors] gyro = 5 must be within 0 to 1"),
                         ({"seed": 2.5}, "[sensors] seed = 2.5 must be a whole number"),
                         ({"gps_rate": 400.0}, "[sensors] gps_rate = 400 must be within 1 to 50"),
                         ({"mag_year": 2040.0}, "[sensors] mag_year = 2040 must be within 2025 to 2030"),
                         ({"noise": 1}, "[sensors] noise = 1 must be true or false"),
                         ({"gyro_noise": 0.1}, "unknown key 'gyro_noise' in [sensors]")):
        with pytest.raises(ScenarioError, match=words.replace("[", r"\[").replace("]", r"\]")):
            parse_environment({"sensors": table})


# NCEI's WMM2025 test values (WMM2025_TestValues.txt): year, height (km), latitude, longitude, declination (deg)
WMM_TEST = [(2025.0, 28, 89.0, -121.0, -99.77), (2025.0, 48, 80.0, -96.0, -29.91), (2025.0, 54, 82.0, 87.0, 54.89),
            (2025.0, 65, 43.0, 93.0, 0.50), (2025.0, 51, -33.0, 109.0, -5.49), (2025.0, 39, -59.0, -8.0, -15.75),
            (2025.0, 3, -50.0, -103.0, 27.96), (2025.0, 66, 14.0, 143.0, -0.19), (2025.0, 18, 0.0, 21.0, 1.29),
            (2025.5, 6, -36.0, -137.0, 20.28), (2025.5, 63, 26.0, 81.0, 0.51), (2025.5, 44, 33.0, -118.0, 11.10),
            (2026.0, 74, -57.0, 3.0, -22.51), (2026.0, 46, -24.0, -122.0, 14.01), (2026.0, 69, 23.0, 63.0, 1.17),
            (2027.0, 37, -66.0, -5.0, -17.22), (2027.0, 44, 22.0, 174.0, 6.46), (2028.0, 49, 20.0, 167.0, 5.10),
            (2029.0, 57, 34.0, -13.0, -1.89)]


def test_the_geomagnetic_field_is_ncei_s_wmm2025() -> None:
    for year, h, lat, lon, decl in WMM_TEST:
        assert field(lat, lon, h * 1000.0, year).declination == pytest.approx(decl, abs=0.006), (lat, lon)
    # the full vector of two of them, nT
    for (year, h, lat, lon), xyz in (((2025.0, 28, 89, -121), (-255.388723, -1482.460628, 56194.288771)),
                                     ((2025.0, 65, 43, 93), (24299.852822, 210.517066, 50037.923998))):
        got = [v * 1e5 for v in field(lat, lon, h * 1000.0, year).ned]
        assert got == pytest.approx(xyz, abs=1e-3)
    with pytest.raises(ValueError, match="outside WMM2025's validity"):
        field(43.5, 1.4, 0.0, 2031.0)
