"""The fake sysfs motor tree: the BeagleBone's PWM and GPIO files, mirrored into the world.

When the real runner drives "hardware" in a split-process simulation, it writes the Linux
sysfs ABI under a root folder instead of ``/``, and ``SysfsMotorMirror`` reads those files
and applies them to ``SimWorld``. The layout (agreed with the runner):

    <root>/sys/class/pwm/pwmchip<C>/{export,unexport,npwm}
    <root>/sys/class/pwm/pwmchip<C>/pwm<M>/{period,duty_cycle,enable,polarity}
    <root>/sys/class/gpio/{export,unexport}
    <root>/sys/class/gpio/gpio<N>/{direction,value}

``period`` and ``duty_cycle`` in ns (decimal text), ``enable`` 0/1, ``polarity``
``normal``/``inversed``; one direction GPIO per motor, ``value`` 1 = that wheel drives the
rover forward, 0 = backwards. Duty % = 100 * duty_cycle / period (inverted for
``inversed``), 0 when disabled, when period is 0, or when a file is missing or unreadable.
``make_fake_sysfs`` creates the tree as it is right after export (period 0, disabled,
GPIO "in" 0), so a runner must do the full set-up it does on hardware; a fake tree cannot
create directories on ``export``, so write ``export`` only when the channel directory is
missing (on hardware that also avoids EBUSY).

Default channels (``DEFAULT_CHANNELS``; chip numbers vary by kernel, check
``/sys/class/pwm/pwmchip*/device``):

    motor1 front-right  pwmchip4/pwm0  P9_14 EHRPWM1A   gpio66 P8_7
    motor2 front-left   pwmchip4/pwm1  P9_16 EHRPWM1B   gpio67 P8_8
    motor3 rear-right   pwmchip7/pwm0  P8_19 EHRPWM2A   gpio69 P8_9
    motor4 rear-left    pwmchip7/pwm1  P8_13 EHRPWM2B   gpio68 P8_10
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from rover_tui.sim.world import SimWorld

DEFAULT_PERIOD_NS = 50_000  # 20 kHz, above hearing; the thesis's Arduino used ~500 Hz


@dataclass(frozen=True, slots=True)
class MotorChannel:
    """Where one motor's PWM and direction live in sysfs."""

    name: str
    pwm_chip: int
    pwm_index: int
    dir_gpio: int
    pwm_pin: str = ""  # BeagleBone header pin, for people
    dir_pin: str = ""

    def pwm_dir(self, root: Path) -> Path:
        return root / "sys/class/pwm" / f"pwmchip{self.pwm_chip}" / f"pwm{self.pwm_index}"

    def gpio_dir(self, root: Path) -> Path:
        return root / "sys/class/gpio" / f"gpio{self.dir_gpio}"


DEFAULT_CHANNELS: tuple[MotorChannel, ...] = (
    MotorChannel("motor1 front-right", 4, 0, 66, "P9_14", "P8_7"),
    MotorChannel("motor2 front-left", 4, 1, 67, "P9_16", "P8_8"),
    MotorChannel("motor3 rear-right", 7, 0, 69, "P8_19", "P8_9"),
    MotorChannel("motor4 rear-left", 7, 1, 68, "P8_13", "P8_10"),
)


def make_fake_sysfs(root: str | Path,
                    channels: tuple[MotorChannel, ...] = DEFAULT_CHANNELS) -> Path:
    """Create (or reset) the tree under ``root`` as right after export; returns ``root``."""
    base = Path(root)
    for ch in channels:
        chip = ch.pwm_dir(base).parent
        chip.mkdir(parents=True, exist_ok=True)
        for name, text in (("export", ""), ("unexport", ""), ("npwm", "2\n")):
            (chip / name).write_text(text)
        pwm = ch.pwm_dir(base)
        pwm.mkdir(exist_ok=True)
        for name, text in (("period", "0\n"), ("duty_cycle", "0\n"), ("enable", "0\n"),
                           ("polarity", "normal\n")):
            (pwm / name).write_text(text)
        gpio = ch.gpio_dir(base)
        gpio.mkdir(parents=True, exist_ok=True)
        (gpio.parent / "export").write_text("")
        (gpio.parent / "unexport").write_text("")
        (gpio / "direction").write_text("in\n")
        (gpio / "value").write_text("0\n")
    return base


def write_motor_pct(root: str | Path, channel: MotorChannel, pct: float,
                    period_ns: int = DEFAULT_PERIOD_NS) -> None:
    """Write a signed duty (%) the way a driver should: period, duty, direction, enable."""
    base = Path(root)
    pwm, gpio = channel.pwm_dir(base), channel.gpio_dir(base)
    duty = round(min(100.0, abs(pct)) / 100.0 * period_ns)
    (pwm / "period").write_text(f"{period_ns}\n")
    (pwm / "duty_cycle").write_text(f"{duty}\n")
    (gpio / "direction").write_text("out\n")
    (gpio / "value").write_text("1\n" if pct >= 0 else "0\n")
    (pwm / "enable").write_text("1\n")


def _read(path: Path) -> str | None:
    try:
        return path.read_text().strip()
    except OSError:
        return None


def read_motor_pct(root: str | Path, channel: MotorChannel) -> tuple[float, str | None]:
    """(signed duty %, problem or None) of one motor from the tree."""
    base = Path(root)
    pwm, gpio = channel.pwm_dir(base), channel.gpio_dir(base)
    texts = {n: _read(pwm / n) for n in ("period", "duty_cycle", "enable", "polarity")}
    value = _read(gpio / "value")
    missing = [n for n, t in texts.items() if t is None] + ([] if value is not None else ["value"])
    if missing:
        return 0.0, f"{channel.name}: cannot read {', '.join(missing)}"
    try:
        period, duty, enable = (int(texts[n] or "") for n in ("period", "duty_cycle", "enable"))
    except ValueError:
        return 0.0, f"{channel.name}: period/duty_cycle/enable are not integers: {texts}"
    if enable != 1 or period <= 0:
        return 0.0, None
    pct = 100.0 * min(max(duty, 0), period) / period
    if texts["polarity"] == "inversed":
        pct = 100.0 - pct
    return (pct if value == "1" else -pct), None


class SysfsMotorMirror:
    """Reads the fake tree and applies the four duties to the world when they change."""

    def __init__(self, root: str | Path, world: SimWorld,
                 channels: tuple[MotorChannel, ...] = DEFAULT_CHANNELS) -> None:
        if len(channels) != 4:
            raise ValueError(f"expected 4 channels (motor1..motor4); got {len(channels)}")
        self.root = Path(root)
        self.world = world
        self.channels = channels
        self.last_pct: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
        self.problems: tuple[str, ...] = ()
        self.updates = 0

    def poll(self) -> tuple[float, float, float, float]:
        """Read all channels; apply to the world at its clock's now if anything changed."""
        results = [read_motor_pct(self.root, ch) for ch in self.channels]
        pct = (results[0][0], results[1][0], results[2][0], results[3][0])
        self.problems = tuple(p for _, p in results if p is not None)
        if pct != self.last_pct:
            self.last_pct = pct
            self.world.set_motor_pwm(*pct)
            self.updates += 1
        return pct
