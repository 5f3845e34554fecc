"""The rover config file: the shipped examples parse, problems name file, line and field."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from rover_tui.errors import ConfigError
from rover_tui.link.hostlink_auth import load_key_file
from rover_tui.link.xbee import FrameFamily
from rover_tui.rover.config import (
    DEFAULT_MOTOR_CHANNELS,
    RoverConfig,
    ekf_params,
    load_config,
    parse_config,
)
from rover_tui.sim.sysfs import DEFAULT_CHANNELS
from tests.rover.helpers import ROOT

CONFIGS = ROOT / "configs"


def test_beaglebone_example_has_the_thesis_uarts() -> None:
    c = load_config(CONFIGS / "beaglebone.yaml")
    assert (c.rcm.url, c.rcm.baud) == ("/dev/ttyO1", 115200)
    assert c.imu.url == "/dev/ttyO4" and c.imu.rate_hz == 100
    assert c.xbee.url == "/dev/ttyO5" and c.xbee.mode == "transparent" and c.xbee.api_mode == 0
    assert c.xbee.family is FrameFamily.IEEE802154_16 and c.xbee.dest_addr == 1
    assert c.motors.driver == "sysfs" and c.motors.sysfs_root == Path("/")
    assert c.safety.watchdog_s == 0.2 and c.ranging.pii == 5
    assert "{boot}" in str(c.log.path)


def test_sim_example_resolves_relative_paths_and_its_key_loads() -> None:
    c = load_config(CONFIGS / "sim.yaml")
    assert c.site_file is not None and c.site_file.resolve() == (ROOT / "sites/default.yaml")
    assert c.link.key_file is not None
    assert len(load_key_file(c.link.key_file)) == 32


def test_motor_defaults_agree_with_the_simulators_sysfs_mirror() -> None:
    ours = [(c.pwm_chip, c.pwm_index, c.dir_gpio) for c in DEFAULT_MOTOR_CHANNELS]
    theirs = [(c.pwm_chip, c.pwm_index, c.dir_gpio) for c in DEFAULT_CHANNELS]
    assert ours == theirs


def test_every_problem_is_reported_with_line_and_field() -> None:
    text = """\
devices:
  rcm: {url: /dev/ttyO1, baud: 12345}
  imu: {url: /dev/ttyO4, rate_hz: 30}
  xbee: {url: /dev/ttyO5, mode: api3}
ranging: {pii: 12, polcy: strict}
filter: {kind: kalman, params: {gate_probability: 2.0}}
control: {left_base_pct: -5}
safety: {on_link_lost: panic}
motors: {motor5: {}}
"""
    with pytest.raises(ConfigError) as e:
        parse_config(text, "bad.yaml")
    got = {(i.line, i.field) for i in e.value.issues}
    assert (2, "devices.rcm.baud") in got
    assert (3, "devices.imu.rate_hz") in got
    assert (4, "devices.xbee.mode") in got
    assert (5, "ranging.pii") in got and (5, "ranging.polcy") in got
    assert (6, "filter.kind") in got and (6, "filter.params.gate_probability") in got
    assert (7, "control.left_base_pct") in got
    assert (8, "safety.on_link_lost") in got
    assert (9, "motors.motor5") in got
    assert all(i.file == "bad.yaml" for i in e.value.issues)
    assert "did you mean 'policy'" in str(e.value)


def test_overrides_reach_the_nav_core() -> None:
    c = parse_config("filter: {params: {gate_probability: 0.99}}\ncontrol: {stop_lag_s: 0.2}\n")
    assert ekf_params(c).gate_probability == 0.99
    assert dict(c.control) == {"stop_lag_s": 0.2}


def test_defaults_and_budget() -> None:
    c = RoverConfig()
    assert c.budget_bytes_s() == pytest.approx(0.6 * 115200 / 10)
    c2 = parse_config("link: {budget_bytes_s: 500}\n")
    assert c2.budget_bytes_s() == 500


def test_unreadable_and_invalid_files() -> None:
    with pytest.raises(ConfigError, match="cannot read rover config"):
        load_config("/nonexistent/rover.yaml")
    with pytest.raises(ConfigError, match="not valid YAML"):
        parse_config("devices: [unclosed\n", "x.yaml")
    with pytest.raises(ConfigError, match="empty"):
        parse_config("", "x.yaml")


def test_the_ranging_schedule_and_the_filter_engine() -> None:
    c = RoverConfig()
    assert (c.ranging.schedule, c.filter.engine, c.control_hz) == ("tick", "float", 10.0)
    c2 = parse_config("ranging: {schedule: reply}\nfilter: {engine: filterpy}\n")
    assert (c2.ranging.schedule, c2.filter.engine) == ("reply", "filterpy")
    with pytest.raises(ConfigError) as exc:
        parse_config("ranging: {schedule: often}\nfilter: {engine: fast}\n", "x.yaml")
    fields = {i.field for i in exc.value.issues}
    assert fields == {"ranging.schedule", "filter.engine"}
    for name in ("beaglebone.yaml", "sim.yaml"):
        shipped = load_config(CONFIGS / name) if name == "sim.yaml" else \
            parse_config((CONFIGS / name).read_text(), str(CONFIGS / name))
        assert (shipped.ranging.schedule, shipped.filter.engine) == ("tick", "float")


@pytest.mark.parametrize("device", [
    "rcm: {baud: 115200}",       # no url: was a TypeError from PortConfig
    "imu: {rate_hz: 50}",
    "xbee: /dev/ttyO5",          # not a mapping at all
])
def test_a_device_without_a_url_is_an_issue_with_its_line(device: str) -> None:
    name = device.split(":")[0]
    with pytest.raises(ConfigError) as exc:
        parse_config(f"rover_id: 3\ndevices:\n  {device}\n", "d.yaml")
    assert (3, f"devices.{name}.url") in {(i.line, i.field) for i in exc.value.issues}
    assert "missing required key 'url'" in str(exc.value)


def test_an_override_check_of_several_fields_names_the_override_and_its_line() -> None:
    """ControlParams' "left: expected 0 < min <= base <= max" names no field: the line is
    the override without which the problem goes away."""
    with pytest.raises(ConfigError) as exc:
        parse_config("rover_id: 3\ncontrol: {left_base_pct: 500}\n", "c.yaml")
    (issue,) = exc.value.issues
    assert (issue.line, issue.field) == (2, "control.left_base_pct") and "left:" in issue.message
    with pytest.raises(ConfigError) as exc:
        parse_config("control:\n  stop_lag_s: 0.2\n  left_max_pct: 60\n", "c.yaml")
    (issue,) = exc.value.issues
    assert (issue.line, issue.field) == (3, "control.left_max_pct")


def test_the_lines_of_the_files_a_config_names_are_kept() -> None:
    c = load_config(CONFIGS / "beaglebone.yaml")
    text = (CONFIGS / "beaglebone.yaml").read_text().splitlines()
    site = next(n for n, line in enumerate(text, 1) if line.startswith("site:"))
    key = next(n for n, line in enumerate(text, 1) if line.lstrip().startswith("key_file:"))
    assert (c.line_of("site"), c.line_of("link.key_file")) == (site, key)
    assert c.line_of("log.path") is not None and c.line_of("nope") is None
    assert c == dataclasses.replace(c, lines=())  # not part of the value


def test_an_unsupported_yaml_tag_is_an_issue_not_a_traceback() -> None:
    with pytest.raises(ConfigError) as exc:
        parse_config("ranging:\n  pii: !foo 5\n", "t.yaml")
    (issue,) = exc.value.issues
    assert (issue.line, issue.field) == (2, "ranging.pii")
    assert "unsupported YAML tag '!foo'" in issue.message


def test_a_watchdog_shorter_than_a_control_tick_and_a_half_is_an_issue() -> None:
    # The loop feeds the watchdog once a tick: 0.12 s at 10 Hz cuts the motors whenever a
    # tick is 20 ms late; 0.08 s cuts them between every two ticks.
    with pytest.raises(ConfigError) as e:
        parse_config("control_hz: 10\nsafety:\n  watchdog_s: 0.12\n", "short.yaml")
    (issue,) = e.value.issues
    assert (issue.file, issue.line, issue.field) == ("short.yaml", 3, "safety.watchdog_s")
    assert "leaves a tick 20 ms to be late" in issue.message
    assert "at least 1.5 ticks (0.15 s)" in issue.message and "control_hz 10" in issue.message
    with pytest.raises(ConfigError, match="between every two control ticks"):
        parse_config("safety: {watchdog_s: 0.08}\n")
    # The faster loop makes the same watchdog fine; the default one suits every rate allowed.
    assert parse_config("control_hz: 20\nsafety: {watchdog_s: 0.12}\n").safety.watchdog_s == 0.12
    assert parse_config("safety: {watchdog_s: 0.15}\n").control_hz == 10.0
    assert parse_config("control_hz: 10\n").safety.watchdog_s == 0.2
