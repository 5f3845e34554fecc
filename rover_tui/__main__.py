"""``rover-tui``: the operator TUI. Parses the command line, builds ``Settings`` once,
loads the key and the site, and runs the app.

With no arguments it starts a simulated rover (``rover-runner --sim``) and connects to it
through the real link code, and opens ``missions/square-1m.yaml`` when it exists, so a
newcomer sees a live rover at once (``make run``). Bad arguments and unreadable or invalid
files end with one clear line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from importlib.metadata import version
from pathlib import Path

from rover_tui.config import API_MODES, THEMES, Settings, load_settings
from rover_tui.errors import ConfigError
from rover_tui.link.hostlink_auth import load_key_file
from rover_tui.nav.mission import load_mission
from rover_tui.nav.site import DEFAULT_SITE, Site, load_site

__all__ = ["build", "main", "parser"]

DEFAULT_MISSION = Path("missions/square-1m.yaml")


class CliError(Exception):
    """A one-line reason why the TUI cannot start."""


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="rover-tui",
        description="Operator TUI for the UWB rover: plan, upload, watch and control a "
                    "mission. Without --link it starts a simulated rover.")
    p.add_argument("--link", metavar="URL",
                   help="the XBee: a device path (/dev/ttyUSB0) or pyserial URL "
                        "(socket://host:port, loop://); default: a simulated rover")
    p.add_argument("--baud", type=int, help="the XBee UART rate (default 9600)")
    p.add_argument("--api-mode", type=int, choices=API_MODES,
                   help="the XBee AP setting: 0 transparent, 1 API, 2 API escaped")
    p.add_argument("--key-file", type=Path, metavar="FILE",
                   help="hex link key shared with the rover (or link.key_file in --config)")
    p.add_argument("--config", type=Path, metavar="FILE", help="operator settings YAML")
    p.add_argument("--mission", type=Path, metavar="FILE", help="open this mission")
    p.add_argument("--autostart", action="store_true",
                   help="upload and start the mission once the rover is connected")
    p.add_argument("--site", type=Path, metavar="FILE", help="the site file (anchors)")
    p.add_argument("--logs", type=Path, metavar="DIR", help="where session logs go")
    p.add_argument("--no-record", action="store_true", help="do not record this session")
    p.add_argument("--theme", choices=tuple(THEMES), help="colour theme (toggle: ctrl+t)")
    p.add_argument("--sim-speed", type=float, metavar="X",
                   help="run the simulated rover X times faster than real time")
    p.add_argument("--sim-arg", action="append", default=[], metavar="ARG",
                   help="an extra argument for rover-runner --sim (repeatable; write "
                        "--sim-arg=--seed)")
    p.add_argument("--version", action="version", version=f"rover-tui {version('rover_tui')}")
    return p


def _one_line(exc: ConfigError) -> str:
    issues = exc.issues
    more = f" (and {len(issues) - 1} more)" if len(issues) > 1 else ""
    return f"{issues[0]}{more}" if issues else str(exc)


def build(argv: Sequence[str]) -> tuple[Settings, bytes, Site]:
    """Settings, key and site from the command line; ``CliError`` says what is wrong."""
    args = parser().parse_args(argv)
    try:
        s = load_settings(args.config) if args.config else Settings()
    except ConfigError as exc:
        raise CliError(_one_line(exc)) from exc
    changes: dict[str, object] = {}
    for name, value in (("link_url", args.link), ("baud", args.baud),
                        ("api_mode", args.api_mode), ("key_file", args.key_file),
                        ("site_file", args.site), ("mission_file", args.mission),
                        ("logs_dir", args.logs), ("theme", args.theme)):
        if value is not None:
            changes[name] = value
    if args.autostart:
        changes["autostart"] = True
    if args.no_record:
        changes["record"] = False
    sim_args = list(args.sim_arg)
    if args.sim_speed is not None:
        if not args.sim_speed > 0:
            raise CliError(f"--sim-speed must be > 0, got {args.sim_speed:g}")
        sim_args += ["--speed", f"{args.sim_speed:g}"]
    if sim_args:
        changes["sim_args"] = tuple(sim_args)
    s = s.replace(**changes)
    if s.mission_file is None and DEFAULT_MISSION.exists():
        s = s.replace(mission_file=DEFAULT_MISSION)
    if s.baud <= 0:
        raise CliError(f"--baud must be positive, got {s.baud}")
    if s.link_url is not None and not s.link_url.strip():
        raise CliError("--link needs a device path or URL")
    if s.simulated and s.api_mode != 0:
        raise CliError("the simulated rover is a transparent-mode radio: --api-mode needs "
                       "--link")
    try:
        key = load_key_file(s.effective_key_file())
        site = load_site(s.site_file) if s.site_file is not None else DEFAULT_SITE
        if s.mission_file is not None and not s.mission_file.is_file():
            raise CliError(f"mission file not found: {s.mission_file}")
        if s.autostart:
            if s.mission_file is None:
                raise CliError("--autostart needs a mission (--mission FILE)")
            load_mission(s.mission_file, site)  # autostart only runs a valid mission
    except ConfigError as exc:
        raise CliError(_one_line(exc)) from exc
    return s, key, site


def main(argv: Sequence[str] | None = None) -> int:
    try:
        settings, key, site = build(sys.argv[1:] if argv is None else argv)
    except CliError as exc:
        print(f"rover-tui: error: {exc}", file=sys.stderr)
        return 2
    from rover_tui.app import RoverApp

    app = RoverApp(settings, key=key, site=site)
    try:
        app.run()
    finally:
        if app.link is not None:
            app.link.close()  # the simulated rover must not outlive the TUI
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
