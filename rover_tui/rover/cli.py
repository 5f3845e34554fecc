"""``rover-runner``: the headless rover program (hardware, simulation, replay).

    rover-runner --config FILE                       run on the rover's hardware
    rover-runner --sim --mission FILE [--site FILE] [--sim-config FILE] [--seed N]
                 [--config FILE] [--log FILE] [--speed max|realtime|X]
    rover-runner --sim [--serve tcp|pty] [--host H] [--port N] [--key-file FILE]
                 [--start X_CM,Y_CM,HEADING_DEG] ...
    rover-runner --replay LOG

With ``--mission`` the simulated rover uploads the mission to itself over the link (the
same plan bytes and plan id an operator's TUI would send), starts it, and prints as its
LAST stdout line one JSON summary: ``status`` (completed / aborted / fault), ``steps_done``,
``final_error_cm``, ``stop_errors_cm`` (per forward leg), ``cross_track_rmse_cm``,
``heading_errors_deg`` (per turn), ``sim_time_s``, ``wall_time_s``, ``cpu_time_s`` and
``fault`` when it did not complete. Exit status 0 only for ``completed``; 1 for a run that
did not complete; 2 for bad arguments, files or config (one line per problem, no trace).

Without ``--mission`` it serves its host link (transparent XBee stream) on a local TCP
port or a pseudo-terminal, printing ``host link: URL`` first, and runs in real time until
SIGTERM or SIGINT (motors stop, log closed, exit 0). A host that connects gets a heartbeat
at once. ``--start`` places the simulated rover (e.g. at a mission's start, so it can be
started at once); it overrides the sim config's ``start``.

This module imports the simulator only for ``--sim`` and never the UI (Textual, Rich), so
the rover's start-up stays light.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from rover_tui.errors import ConfigError, Issue, RoverError

PROG = "rover-runner"
DEV_KEY = Path(__file__).resolve().parents[2] / "configs" / "dev-link.key"


def _speed(text: str) -> float:
    """max -> inf (as fast as the CPU allows), realtime -> 1, else the factor."""
    if text == "max":
        return math.inf
    if text == "realtime":
        return 1.0
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected max, realtime or a factor; got {text!r}")
    if not value > 0:
        raise argparse.ArgumentTypeError(f"the speed factor must be > 0; got {text!r}")
    return value


def _start(text: str) -> Any:
    """X_CM,Y_CM,HEADING_DEG -> Pose2D (as rover-sim's --start)."""
    from rover_tui.nav.types import Pose2D

    try:
        x_cm, y_cm, heading_deg = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected X_CM,Y_CM,HEADING_DEG (e.g. 0,100,90); got {text!r}") from None
    if not all(math.isfinite(v) for v in (x_cm, y_cm, heading_deg)):
        raise argparse.ArgumentTypeError(f"expected finite numbers; got {text!r}")
    return Pose2D(x_cm / 100.0, y_cm / 100.0, math.radians(heading_deg))


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description="The headless rover program.")
    mode = p.add_argument_group("mode")
    mode.add_argument("--config", help="rover config YAML (hardware; optional with --sim)")
    mode.add_argument("--sim", action="store_true", help="run on the simulator")
    mode.add_argument("--replay", metavar="LOG", help="re-run the navigation core on a log")
    sim = p.add_argument_group("simulation")
    sim.add_argument("--mission", help="mission YAML to run with no host")
    sim.add_argument("--site", help="site YAML (default: the config's, else the thesis site)")
    sim.add_argument("--sim-config", help="simulator config YAML")
    sim.add_argument("--seed", type=int, help="simulator seed (overrides the sim config's)")
    sim.add_argument("--log", help="JSON-lines run log to write")
    sim.add_argument("--speed", type=_speed, default=None,
                     help="max (default with --mission), realtime (default when serving) "
                          "or a factor X")
    sim.add_argument("--serve", choices=("tcp", "pty"), default="tcp",
                     help="where to serve the host link without --mission")
    sim.add_argument("--host", default="127.0.0.1", help="TCP address to serve on")
    sim.add_argument("--port", type=int, default=0, help="TCP port (0: any free port)")
    sim.add_argument("--key-file", help="link key file (default: the config's, else "
                                        "configs/dev-link.key when serving)")
    sim.add_argument("--start", type=_start, metavar="X_CM,Y_CM,HEADING_DEG",
                     help="where the simulated rover starts when serving (default: the sim "
                          "config's start)")
    return p


def _fail(issues: Sequence[Issue] | str) -> int:
    lines = [issues] if isinstance(issues, str) else [str(i) for i in issues]
    for line in lines:
        print(f"{PROG}: error: {line}", file=sys.stderr)
    return 2


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        if args.replay:
            return _replay(args.replay)
        if args.sim:
            return _sim(args)
        if args.config:
            return _hardware(args)
        return _fail("give --config FILE (hardware), --sim (simulation) or --replay LOG")
    except ConfigError as exc:
        return _fail(exc.issues)
    except RoverError as exc:
        return _fail(str(exc))
    except OSError as exc:
        return _fail(f"{exc.filename or ''}: {exc.strerror or exc}".lstrip(": "))


def _on_signals(stop: Callable[[], None]) -> None:
    def handler(signum: int, frame: object) -> None:
        stop()
    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)


# -- replay -------------------------------------------------------------------------------
def _replay(path: str) -> int:
    from rover_tui.rover.replay import replay

    rep = replay(path)
    print(f"replayed {rep.ticks} ticks, {rep.ranges} ranges, {rep.imu_samples} IMU samples, "
          f"{rep.commands} commands, {rep.plans} plans from {path}"
          f"{' (torn last line ignored)' if rep.torn_tail else ''}")
    if rep.exact:
        print("estimates, wheel commands and states: reproduced exactly")
    else:
        print(f"MISMATCH: {rep.estimate_mismatches} estimates (max {rep.max_position_diff_m * 1000:.3f}"
              f" mm), {rep.command_mismatches} commands, {rep.state_mismatches} states, first "
              f"at t = {rep.first_mismatch_t_s} s")
    if rep.logged_truth_rmse_m is not None and rep.replay_truth_rmse_m is not None:
        print(f"position error vs truth: logged {rep.logged_truth_rmse_m * 100:.2f} cm RMS, "
              f"replayed {rep.replay_truth_rmse_m * 100:.2f} cm RMS")
    print(json.dumps(rep.as_dict()))
    return 0 if rep.exact else 1


# -- shared loading -----------------------------------------------------------------------
def _rover_config(args: argparse.Namespace) -> Any:
    from rover_tui.rover.config import RoverConfig, load_config

    return load_config(args.config) if args.config else RoverConfig()


def _site(args: argparse.Namespace, cfg: Any) -> Any:
    from rover_tui.nav.site import DEFAULT_SITE, load_site

    if getattr(args, "site", None):
        return load_site(args.site)
    return load_site(cfg.site_file) if cfg.site_file is not None else DEFAULT_SITE


def _key(path: str | Path | None, *, required: bool) -> bytes | None:
    from rover_tui.link.hostlink_auth import load_key_file

    if path is not None:
        return load_key_file(path)
    if required:
        raise ConfigError(Issue("no link key: set link.key_file in the config or pass "
                                "--key-file", field="link.key_file"))
    return None


# -- hardware -----------------------------------------------------------------------------
def _hardware(args: argparse.Namespace) -> int:
    from rover_tui.link.hostlink_auth import new_boot_id
    from rover_tui.link.transport import PolledLink
    from rover_tui.rover.core import RoverCore
    from rover_tui.rover.motors import make_motors
    from rover_tui.rover.realtime import RealtimeLoop
    from rover_tui.rover.runlog import RunLog

    cfg = _rover_config(args)
    site = _site(args, cfg)
    key = _key(args.key_file or cfg.link.key_file, required=True)
    assert key is not None
    boot = new_boot_id()
    log = None
    if cfg.log.path is not None:
        log = RunLog(str(cfg.log.path).replace("{boot}", f"{boot:016x}"))
    clock = time.monotonic
    now = clock()
    core = RoverCore(cfg, site, key, boot_id=boot, start_s=now, log=log)
    core.write_header(now, config=cfg.source, argv=sys.argv[1:])
    motors = make_motors(cfg.motors, cfg.safety.watchdog_s)
    ports = {
        "rcm": PolledLink(cfg.rcm.url, RealtimeLoop.link_callback(core, "rcm", clock),
                          baudrate=cfg.rcm.baud),
        "imu": PolledLink(cfg.imu.url, RealtimeLoop.link_callback(core, "imu", clock),
                          baudrate=cfg.imu.baud),
        "host": PolledLink(cfg.xbee.url, baudrate=cfg.xbee.baud),
    }
    loop = RealtimeLoop(core, ports, motors, control_hz=cfg.control_hz, clock=clock)
    _on_signals(loop.stop)
    print(f"{PROG}: boot {boot:016x}; rcm {cfg.rcm.url}, imu {cfg.imu.url}, xbee "
          f"{cfg.xbee.url} ({cfg.xbee.mode}); log {log.path if log else 'off'}", flush=True)
    try:
        loop.run()
    finally:
        for link in ports.values():
            link.close()
    return 0


# -- simulation ---------------------------------------------------------------------------
def _sim(args: argparse.Namespace) -> int:
    import dataclasses

    from rover_tui.nav.mission import load_mission
    from rover_tui.sim.config import SimConfig, load_sim_config

    cfg = _rover_config(args)
    site = _site(args, cfg)
    sim = load_sim_config(args.sim_config, site) if args.sim_config else SimConfig()
    if args.seed is not None:
        if not 0 <= args.seed < 2**63:
            return _fail(f"--seed must be in 0..2^63-1; got {args.seed}")
        sim = dataclasses.replace(sim, seed=args.seed)
    if args.log:
        cfg = dataclasses.replace(cfg, log=dataclasses.replace(cfg.log, path=Path(args.log)))
    log_path = cfg.log.path
    if args.mission:
        if args.start is not None:
            return _fail("--start is for serving: with --mission the rover starts at the "
                         "mission's start")
        mission = load_mission(args.mission, site)
        key = _key(args.key_file or cfg.link.key_file, required=False)
        speed = None if args.speed is None or math.isinf(args.speed) else args.speed
        return _sim_mission(cfg, site, sim, mission, key, log_path, speed)
    key_path = args.key_file or cfg.link.key_file or (DEV_KEY if DEV_KEY.exists() else None)
    key = _key(key_path, required=True)
    assert key is not None
    speed = 1.0 if args.speed is None else args.speed
    if math.isinf(speed):
        return _fail("--speed max needs --mission: a served rover runs at a paced speed")
    return _sim_serve(cfg, site, sim, key, log_path, speed, args)


def _sim_mission(cfg: Any, site: Any, sim: Any, mission: Any, key: bytes | None,
                 log_path: Path | None, speed: float | None) -> int:
    from rover_tui.rover.simrun import build, summary

    run = build(site, sim, cfg, mission=mission, key=key, log_path=log_path, speed=speed)
    _on_signals(run.loop.stop)
    wall0, cpu0 = time.monotonic(), time.process_time()
    run.loop.run(run.limit_s)
    result = summary(run, wall_s=time.monotonic() - wall0, cpu_s=time.process_time() - cpu0)
    print(json.dumps(result), flush=True)
    return 0 if result["status"] == "completed" else 1


def _sim_serve(cfg: Any, site: Any, sim: Any, key: bytes, log_path: Path | None,
               speed: float, args: argparse.Namespace) -> int:
    from rover_tui.rover.hostports import PtyHostPort, TcpHostPort
    from rover_tui.rover.simrun import build

    port: TcpHostPort | PtyHostPort
    port = PtyHostPort() if args.serve == "pty" else TcpHostPort(args.host, args.port)
    try:
        run = build(site, sim, cfg, key=key, log_path=log_path, speed=speed, host_port=port,
                    start=args.start)
        _on_signals(run.loop.stop)
        print(f"host link: {port.url}", flush=True)
        print(f"{PROG}: simulated rover {cfg.link.rover_id} serving in "
              f"{'real time' if speed == 1.0 else f'{speed:g}x real time'}; "
              f"pid {os.getpid()}; stop with SIGTERM or Ctrl-C", file=sys.stderr, flush=True)
        run.loop.run()
    finally:
        port.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
