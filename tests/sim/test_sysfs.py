"""The fake sysfs PWM/GPIO tree and its mirror into the world."""

from __future__ import annotations

from pathlib import Path

import pytest

from rover_tui.nav.types import Pose2D
from rover_tui.sim.config import SimConfig
from rover_tui.sim.sysfs import (
    DEFAULT_CHANNELS,
    SysfsMotorMirror,
    make_fake_sysfs,
    read_motor_pct,
    write_motor_pct,
)

from .helpers import still_world


def test_tree_layout_is_the_linux_abi(tmp_path: Path) -> None:
    root = make_fake_sysfs(tmp_path)
    pwm = root / "sys/class/pwm/pwmchip4/pwm0"
    assert sorted(p.name for p in pwm.iterdir()) == ["duty_cycle", "enable", "period", "polarity"]
    assert (root / "sys/class/pwm/pwmchip7/pwm1/period").read_text() == "0\n"
    assert (root / "sys/class/pwm/pwmchip4/npwm").read_text() == "2\n"
    assert (root / "sys/class/gpio/gpio66/direction").read_text() == "in\n"
    assert [c.pwm_pin for c in DEFAULT_CHANNELS] == ["P9_14", "P9_16", "P8_19", "P8_13"]
    for ch in DEFAULT_CHANNELS:
        assert read_motor_pct(root, ch) == (0.0, None)  # as after export: disabled


def test_duty_direction_polarity_enable(tmp_path: Path) -> None:
    root = make_fake_sysfs(tmp_path)
    ch = DEFAULT_CHANNELS[0]
    write_motor_pct(root, ch, 50.0)
    assert read_motor_pct(root, ch) == (50.0, None)
    assert (ch.pwm_dir(root) / "duty_cycle").read_text() == "25000\n"  # of a 50 us period
    write_motor_pct(root, ch, -70.0)
    assert read_motor_pct(root, ch) == (-70.0, None)
    (ch.pwm_dir(root) / "polarity").write_text("inversed\n")
    assert read_motor_pct(root, ch)[0] == pytest.approx(-30.0)
    (ch.pwm_dir(root) / "enable").write_text("0\n")
    assert read_motor_pct(root, ch) == (0.0, None)
    (ch.pwm_dir(root) / "enable").write_text("1\n")
    (ch.pwm_dir(root) / "period").write_text("abc\n")
    pct, problem = read_motor_pct(root, ch)
    assert pct == 0.0 and problem is not None and "not integers" in problem
    (ch.gpio_dir(root) / "value").unlink()
    pct, problem = read_motor_pct(root, ch)
    assert pct == 0.0 and problem is not None and "value" in problem


def test_mirror_drives_the_world(tmp_path: Path) -> None:
    root = make_fake_sysfs(tmp_path)
    clock, w = still_world(SimConfig(wheel_slip_sigma=0.0), Pose2D(0.0, 0.0, 0.0))
    mirror = SysfsMotorMirror(root, w)
    assert mirror.poll() == (0.0, 0.0, 0.0, 0.0) and mirror.updates == 0
    for ch, pct in zip(DEFAULT_CHANNELS, (50.0, 70.0, 50.0, 70.0)):  # motor1..4: thesis PWMs
        write_motor_pct(root, ch, pct)
    clock.advance_to(1.0)
    assert mirror.poll() == (50.0, 70.0, 50.0, 70.0) and mirror.updates == 1
    assert w.motor_pwm_pct == (50.0, 70.0, 50.0, 70.0)
    mirror.poll()
    assert mirror.updates == 1  # unchanged: not re-applied
    clock.advance_to(11.0)
    s = w.state_at_now()
    assert s.speed_m_s == pytest.approx(0.07) and abs(s.heading_rad) < 1e-12
    assert s.x_m == pytest.approx(0.693, abs=1e-4)
    (DEFAULT_CHANNELS[3].gpio_dir(root) / "value").unlink()
    mirror.poll()
    assert mirror.problems and w.motor_pwm_pct[3] == 0.0
    with pytest.raises(ValueError):
        SysfsMotorMirror(root, w, DEFAULT_CHANNELS[:2])
