"""SimConfig: defaults, validation, the YAML form with file/line/field issues, the examples."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from rover_tui.errors import ConfigError
from rover_tui.nav.site import DEFAULT_SITE, Site
from rover_tui.sim.config import (
    FIELD_NAMES,
    Fault,
    NlosEpisode,
    SimConfig,
    load_sim_config,
    parse_sim_config,
)
from rover_tui.sim.rig import SimRig

EXAMPLES = Path(__file__).resolve().parents[2] / "sim-configs"


def issues(text: str, site: Site | None = None
           ) -> list[tuple[int | None, str | None, str]]:
    with pytest.raises(ConfigError) as exc:
        parse_sim_config(text, "t.yaml", site)
    assert all(i.file == "t.yaml" for i in exc.value.issues)
    return [(i.line, i.field, i.message) for i in exc.value.issues]


def test_defaults_are_the_thesis_numbers() -> None:
    c = SimConfig()
    assert (c.range_sigma_mm, c.pii, c.rcm_baud, c.imu_rate_hz, c.yaw_sigma_deg) == (
        23.0, 5, 115200, 100, 1.0)
    assert c.conversation_s == 0.0085
    assert c.motor_gain[1] * 70 == pytest.approx(c.motor_gain[0] * 50)  # straight at 70/50
    assert c.start_pose.heading_rad == pytest.approx(math.pi / 2)
    assert c.bias_mm(101) == 0.0
    assert SimConfig(range_bias_mm=((101, 4.0),)).bias_mm(101) == 4.0


def test_every_example_loads_and_builds_a_rig() -> None:
    names = sorted(p.name for p in EXAMPLES.glob("*.yaml"))
    assert names == ["default.yaml", "dropouts.yaml", "imu-offset.yaml", "motor-mismatch.yaml",
                     "nlos-episode.yaml", "unplug-imu.yaml"]
    for p in EXAMPLES.glob("*.yaml"):
        cfg = load_sim_config(p, DEFAULT_SITE)
        SimRig(cfg)
    assert load_sim_config(EXAMPLES / "default.yaml") == SimConfig()  # spelled-out defaults
    nlos = load_sim_config(EXAMPLES / "nlos-episode.yaml")
    assert nlos.nlos == (NlosEpisode(106, 300.0, 20.0, 35.0, 60.0),)
    unplug = load_sim_config(EXAMPLES / "unplug-imu.yaml")
    assert unplug.faults[0] == Fault("imu", 30.0, 32.0)


def test_full_file_round_trip() -> None:
    text = """
seed: 9
start: {x_cm: 10, y_cm: -20, heading_deg: 45}
range_bias_mm: {101: 12.5, 103: -3}
anchors_in_range: [101, 106]
faults: [{device: rcm, unplug_at_s: 1, replug_at_s: null}, {device: imu, unplug_at_s: 2}]
motor_gain: [1, 1, 1, 1]
"""
    c = parse_sim_config(text)
    assert c.seed == 9 and c.start is not None and c.start.x_m == pytest.approx(0.1)
    assert c.range_bias_mm == ((101, 12.5), (103, -3.0))
    assert c.anchors_in_range == (101, 106)
    assert c.faults == (Fault("rcm", 1.0, None), Fault("imu", 2.0, None))
    assert parse_sim_config("") == SimConfig()
    assert parse_sim_config("anchors_in_range: null").anchors_in_range is None


def test_unknown_keys_and_wrong_types_name_line_and_field() -> None:
    got = issues("seed: 1\nrange_sigma: 20\npii: five\nmotor_gain: [1, 2, 3]\n"
                 "nlos: [{anchor: 106, bias: 3, from_s: 1, to_s: 2}]\n")
    assert (2, "range_sigma", got[0][2]) == got[0] and "did you mean 'range_sigma_mm'" in got[0][2]
    assert got[1][:2] == (3, "pii") and "expected an integer" in got[1][2]
    assert got[2][:2] == (4, "motor_gain") and "expected 4 gains" in got[2][2]
    assert got[3][:2] == (5, "nlos[0].bias") and "unknown key" in got[3][2]
    assert got[4][1] == "nlos[0].bias_mm" and "missing required key" in got[4][2]


def test_out_of_range_values() -> None:
    got = issues("pii: 12\nrange_dropout: 1.5\nimu_rate_hz: 30\nrcm_baud: 12345\n"
                 "range_bias_mm: {101: 9000}\n"
                 "nlos:\n  - {anchor: 106, bias_mm: -1, from_s: 5, to_s: 2}\n"
                 "faults:\n  - {device: imu, unplug_at_s: 3, replug_at_s: 1}\n"
                 "motor_gain: [1, 0, 1, 1]\n")
    by_field = {f: (line, msg) for line, f, msg in got}
    assert by_field["pii"][0] == 1 and "4..10" in by_field["pii"][1]
    assert by_field["range_dropout"][0] == 2
    assert by_field["imu_rate_hz"][0] == 3 and "divisor of 100" in by_field["imu_rate_hz"][1]
    assert by_field["rcm_baud"][0] == 4
    assert by_field["range_bias_mm.101"][0] == 5
    assert by_field["nlos[0].bias_mm"][0] == 7 and by_field["nlos[0]"][0] == 7
    assert by_field["faults[0]"][0] == 9
    assert by_field["motor_gain[1]"][0] == 10


def test_faults_and_devices() -> None:
    got = issues("faults: [{device: gps, unplug_at_s: 1}]")
    assert got[0][1] == "faults[0].device" and "rcm or imu" in got[0][2]
    got = issues("faults:\n - {device: imu, unplug_at_s: 1, replug_at_s: 5}\n"
                 " - {device: imu, unplug_at_s: 3, replug_at_s: 6}\n")
    assert got[0][1] == "faults[1]" and "overlaps" in got[0][2]


def test_a_start_off_the_site_is_an_error_with_its_line() -> None:
    got = issues("seed: 1\nstart: {x_cm: 99999, y_cm: 0, heading_deg: 0}\n", DEFAULT_SITE)
    assert [(line, f) for line, f, _ in got] == [(2, "start")]
    assert "outside site 'default'" in got[0][2]
    parse_sim_config("start: {x_cm: 299, y_cm: 0, heading_deg: 0}\n", "t.yaml", DEFAULT_SITE)


def test_site_check_names_unknown_anchors() -> None:
    got = issues("range_bias_mm: {999: 3}\nnlos: [{anchor: 5, bias_mm: 1, from_s: 0, to_s: 1}]\n"
                 "anchors_in_range: [101, 7]\n", DEFAULT_SITE)
    assert [(line, f) for line, f, _ in got] == [
        (1, "range_bias_mm.999"), (2, "nlos[0].anchor"), (3, "anchors_in_range")]


def test_bad_yaml_and_unreadable_file(tmp_path: Path) -> None:
    got = issues("seed: [1,\n")
    assert "not valid YAML" in got[0][2]
    got = issues("- 1\n- 2\n")
    assert "expected a mapping" in got[0][2]
    with pytest.raises(ConfigError, match="cannot read sim config"):
        load_sim_config(tmp_path / "missing.yaml")


def test_code_built_configs_are_validated_too() -> None:
    with pytest.raises(ConfigError, match="range_sigma_mm"):
        SimConfig(range_sigma_mm=-1.0)
    with pytest.raises(ConfigError, match="motor_gain"):
        SimConfig(motor_gain=(1.0, 1.0, 1.0))  # type: ignore[arg-type]
    with pytest.raises(ConfigError):
        dataclasses.replace(SimConfig(), pii=3)


def test_every_field_is_a_file_key() -> None:
    text = "\n".join(f"{name}: null" for name in FIELD_NAMES if name != "anchors_in_range")
    got = issues(text)
    assert not any("unknown key" in msg for _, _, msg in got)


def test_a_file_that_is_not_utf8_names_the_file_and_byte_offset(tmp_path: Path) -> None:
    p = tmp_path / "latin1.yaml"
    p.write_bytes(b"seed: 1\n\xff\n")
    with pytest.raises(ConfigError) as exc:
        load_sim_config(p)
    [issue] = exc.value.issues
    assert issue.file == str(p) and "cannot read sim config" in issue.message
    assert "position 8" in issue.message  # the byte offset of the bad byte


def test_an_empty_anchors_in_range_is_an_error_not_every_anchor() -> None:
    got = issues("seed: 1\nanchors_in_range: []\n")
    assert [(line, f) for line, f, _ in got] == [(2, "anchors_in_range")]
    assert "at least one anchor id" in got[0][2] and "leave the key out" in got[0][2]
    assert parse_sim_config("seed: 1\n").anchors_in_range is None  # the way to say "all"


def test_an_unsupported_yaml_tag_is_an_issue_not_a_traceback() -> None:
    got = issues("seed: !foo 5\nrange_sigma_mm: !!python/object:os.system 1\n")
    assert got[0][:2] == (1, "seed") and "unsupported YAML tag '!foo'" in got[0][2]
    assert got[1][:2] == (2, "range_sigma_mm") and "tag:yaml.org,2002:python/object" in got[1][2]


def test_numbers_in_exponent_form_are_numbers() -> None:
    cfg = parse_sim_config("range_sigma_mm: 1e1\nyaw_offset_deg: -2.5E1\n", "t.yaml")
    assert (cfg.range_sigma_mm, cfg.yaw_offset_deg) == (10.0, -25.0)
    assert "got str '1e1'" in issues("range_sigma_mm: '1e1'\n")[0][2]  # quoted: text


def test_an_anchor_listed_twice_in_range_is_an_issue() -> None:
    (got,) = issues("seed: 1\nanchors_in_range: [101, 101]\n")
    assert got[:2] == (2, "anchors_in_range") and "listed twice" in got[2]
