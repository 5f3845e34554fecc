"""``rover-runner --config FILE --check``: is this rover ready to run, without running it.

The config, site and key problems are the ones a start would stop at (the CLI collects
them all, not the first). This module adds what a start would only find out by trying:
the serial devices (there, a character device, readable and writable by this user), the
motors' sysfs PWM chips and GPIO (there, or exportable by this user) and the run log's
folder (there, and writable). Each check returns plain problem lines; nothing is
opened, exported or written.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from rover_tui.rover.config import MotorsConfig, RoverConfig
from rover_tui.rover.motors import channel_dirs


def _device(name: str, url: str) -> list[str]:
    if "://" in url:
        return []  # socket://, loop://, spy://: nothing on disk to look at
    try:
        st = os.stat(url)
    except OSError as exc:
        return [f"{name} {url}: {exc.strerror}"]
    if not stat.S_ISCHR(st.st_mode):
        return [f"{name} {url}: not a character device (a serial port is one)"]
    if not os.access(url, os.R_OK | os.W_OK):
        return [(f"{name} {url}: this user ({_user()}) cannot read and write it (is it in "
                 "the dialout group? deploy/README.md step 2)")]
    return []


def _user() -> str:
    try:
        import pwd

        return pwd.getpwuid(os.getuid()).pw_name
    except (ImportError, KeyError):
        return f"uid {os.getuid()}"


def _writable_or_exportable(what: str, directory: Path, export: Path) -> list[str]:
    if directory.is_dir():
        return [] if os.access(directory, os.W_OK) or _files_writable(directory) else [
            f"{what}: {directory} is not writable by this user ({_user()})"]
    if not export.parent.is_dir():
        return [(f"{what}: {export.parent} does not exist (check the PWM overlay / pin mux, "
                 "or the chip number)")]
    if not os.access(export, os.W_OK):
        return [(f"{what}: {export} is not writable by this user ({_user()}); "
                 "deploy/README.md step 2")]
    return []


def _files_writable(directory: Path) -> bool:
    names = ("duty_cycle", "enable") if (directory / "duty_cycle").exists() else ("value",)
    return all(os.access(directory / n, os.W_OK) for n in names)


def motor_problems(cfg: MotorsConfig) -> list[str]:
    if cfg.driver == "none":
        return []
    root = Path(cfg.sysfs_root)
    out: list[str] = []
    for c in cfg.channels:
        pwm, gpio = channel_dirs(c, root)  # the driver's paths; export is beside them
        out += _writable_or_exportable(f"{c.name} PWM", pwm, pwm.parent / "export")
        out += _writable_or_exportable(f"{c.name} direction GPIO", gpio,
                                       gpio.parent / "export")
    return out


def log_problems(path: str | Path | None) -> list[str]:
    if path is None:
        return []
    p = Path(path)
    folder = p.parent
    if not folder.is_dir():  # the runner makes no folders (runlog.RunLog): a typo stays one
        return [f"log {p}: the folder {folder} does not exist"]
    if not os.access(folder, os.W_OK | os.X_OK):
        return [f"log {p}: {folder} is not writable by this user ({_user()})"]
    return []


def hardware_problems(cfg: RoverConfig, log_path: str | Path | None) -> list[str]:
    """Every device, motor and log problem of ``cfg``, one line each."""
    return (_device("rcm", cfg.rcm.url) + _device("imu", cfg.imu.url)
            + _device("xbee", cfg.xbee.url) + motor_problems(cfg.motors)
            + log_problems(log_path))
