"""``rover-runner``: the headless rover program (hardware, simulation, replay).

    rover-runner --config FILE                       run on the rover's hardware
    rover-runner --config FILE --motors-off          every motor channel off, then exit
    rover-runner --config FILE --check               is the rover ready to run? (no I/O)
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

An option the chosen mode would not use (``--replay`` with anything else, a simulation
option without ``--sim``, a serving option with ``--mission``) is an error, not ignored.
On hardware each device port that cannot be opened, and each later change (open again,
lost), is one stderr line and a log event (``realtime.PortWatch``), not one per retry.

This module imports the simulator only for ``--sim`` and never the UI (Textual, Rich), so
the rover's start-up stays light.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import os
import signal
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from rover_tui.errors import ConfigError, Issue, RoverError

PROG = "rover-runner"
PORT_RETRY_MAX_S = 1.0  # a device plugged back in is found within a second (a failed open
# of a missing path costs nothing)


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


def _port(text: str) -> int:
    """A TCP port number, 0..65535 (0: any free port)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a port number; got {text!r}") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"expected 0..65535 (0: any free port); got {value}")
    return value


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description="The headless rover program.")
    mode = p.add_argument_group("mode")
    mode.add_argument("--config", help="rover config YAML (hardware; optional with --sim)")
    mode.add_argument("--sim", action="store_true", help="run on the simulator")
    mode.add_argument("--replay", metavar="LOG",
                      help="re-run the navigation core on a log and compare every tick (exit "
                           "0 reproduced, 1 mismatch, 2 unreadable log)")
    mode.add_argument("--check", action="store_true",
                      help="with --config: report every config, site, key, device, motor and "
                           "log problem, then exit (0 ready, 1 hardware not ready, 2 config)")
    mode.add_argument("--motors-off", action="store_true",
                      help="with --config: duty 0 and disable every motor channel, then exit "
                           "(after a runner died without stopping them; the systemd unit's "
                           "ExecStopPost)")
    sim = p.add_argument_group("simulation")
    sim.add_argument("--mission", help="mission YAML to run with no host")
    sim.add_argument("--site", help="site YAML (default: the config's, else the thesis site)")
    sim.add_argument("--sim-config", help="simulator config YAML")
    sim.add_argument("--seed", type=int, help="simulator seed (overrides the sim config's)")
    sim.add_argument("--log", help="JSON-lines run log to write")
    sim.add_argument("--speed", type=_speed, default=None,
                     help="max (default with --mission), realtime (default when serving) "
                          "or a factor X")
    # Serving defaults are filled in by _check_modes: None tells "not given" apart.
    sim.add_argument("--serve", choices=("tcp", "pty"),
                     help="where to serve the host link without --mission (default: tcp)")
    sim.add_argument("--host", help="TCP address to serve on (default: 127.0.0.1)")
    sim.add_argument("--port", type=_port, help="TCP port (default 0: any free port)")
    sim.add_argument("--key-file", help="link key file (default: the config's, else "
                                        "the package's public development key when serving)")
    sim.add_argument("--start", type=_start, metavar="X_CM,Y_CM,HEADING_DEG",
                     help="where the simulated rover starts when serving (default: the sim "
                          "config's start)")
    return p


def _fail(issues: Sequence[Issue] | str) -> int:
    lines = [issues] if isinstance(issues, str) else [str(i) for i in issues]
    for line in lines:
        print(f"{PROG}: error: {line}", file=sys.stderr)
    return 2


_SIM_ONLY = ("mission", "sim_config", "seed", "log", "speed", "serve", "host", "port",
             "start")


def _check_modes(p: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Options the chosen mode would silently ignore are an argparse error."""
    def given(names: Sequence[str]) -> str:
        return ", ".join(f"--{n.replace('_', '-')}" for n in names
                         if getattr(args, n) is not None and getattr(args, n) is not False)

    if args.replay:
        if extra := given(("config", "sim", "site", "key_file", "motors_off", *_SIM_ONLY)):
            p.error(f"--replay LOG takes no other options; got {extra}")
    elif args.motors_off or args.check:
        flag = "--motors-off" if args.motors_off else "--check"
        if not args.config:
            p.error(f"{flag} needs --config FILE")
        if extra := given(("sim", "site", "key_file", *_SIM_ONLY,
                           *(("check",) if args.motors_off else ()))):
            p.error(f"--config FILE {flag} takes no other options; got {extra}")
    elif not args.sim:
        if extra := given(_SIM_ONLY):
            p.error(f"{extra}: only with --sim")
    elif args.mission:
        if extra := given(("serve", "host", "port")):  # --start: _sim says why
            p.error(f"{extra}: for serving, not with --mission (it needs no host link)")
    elif args.serve == "pty" and (extra := given(("host", "port"))):
        p.error(f"{extra}: only with --serve tcp")
    args.serve = args.serve or "tcp"
    args.host = args.host or "127.0.0.1"
    args.port = args.port if args.port is not None else 0


def main(argv: Sequence[str] | None = None) -> int:
    p = parser()
    args = p.parse_args(argv)
    _check_modes(p, args)
    try:
        if args.replay:
            return _replay(args.replay)
        if args.sim:
            return _sim(args)
        if args.motors_off:
            return _motors_off(args)
        if args.check:
            return _check(args)
        if args.config:
            return _hardware(args)
        return _fail("give --config FILE (hardware), --sim (simulation) or --replay LOG")
    except ConfigError as exc:
        return _fail(exc.issues)
    except RoverError as exc:
        return _fail(str(exc))
    except ModuleNotFoundError as exc:  # an optional package the config asks for
        package = (exc.name or "").split(".")[0]
        if package in ("filterpy", "scipy"):
            return _fail(f"the Python package {package!r} is not installed; it is needed only "
                         "for filter.engine: filterpy or filter.kind: thesis (pip install "
                         "filterpy==2.0.0 scipy), or use the default filter")
        raise
    except BrokenPipeError:  # stdout closed by a reader (| head): not our error to report
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no error at exit
        return 141  # as a shell reports a SIGPIPE'd command
    except OSError as exc:
        return _fail(f"{exc.filename or ''}: {exc.strerror or exc}".lstrip(": "))


def _on_signals(stop: Callable[[str], None]) -> None:
    """SIGTERM and SIGINT call ``stop`` with the signal's name (the summary says why)."""
    def handler(signum: int, frame: object) -> None:
        stop(signal.Signals(signum).name)
    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)


# -- replay -------------------------------------------------------------------------------
def _replay(path: str) -> int:
    from rover_tui.rover.replay import mismatch_text, replay

    rep = replay(path)
    print(f"replayed {rep.ticks} ticks, {rep.ranges} ranges, {rep.imu_samples} IMU samples, "
          f"{rep.commands} commands, {rep.plans} plans from {path}"
          f"{' (torn last line ignored)' if rep.torn_tail else ''}")
    if rep.ticks == 0:
        print("no control tick in the log: nothing to reproduce or contradict")
    elif rep.exact:
        print("estimates, wheel commands and states: reproduced exactly")
    else:
        print(mismatch_text(rep))
    for note in rep.notes:  # one line per run of a log with several; kinds skipped
        print(note)
    if rep.logged_truth_rmse_m is not None and rep.replay_truth_rmse_m is not None:
        print(f"position error vs truth: logged {rep.logged_truth_rmse_m * 100:.2f} cm RMS, "
              f"replayed {rep.replay_truth_rmse_m * 100:.2f} cm RMS")
    print(json.dumps(rep.as_dict()))
    return 0 if rep.exact else 1


# -- shared loading -----------------------------------------------------------------------
def _rover_config(args: argparse.Namespace) -> Any:
    from rover_tui.rover.config import RoverConfig, load_config

    return load_config(args.config) if args.config else RoverConfig()


def _named_by(cfg: Any, name: str) -> str:
    """" (named by FILE, line N, field 'F')": where the config named a file."""
    if cfg.source is None:
        return ""
    line = cfg.line_of(name)
    return f" (named by {cfg.source}{f', line {line}' if line else ''}, field '{name}')"


def _from_config(exc: ConfigError, cfg: Any, name: str) -> ConfigError:
    """``exc`` about a file the config named: its problems with the file as a whole (no
    line of their own: unreadable, missing) also say which config line named it."""
    return ConfigError([dataclasses.replace(i, message=i.message + _named_by(cfg, name))
                        if i.line is None else i for i in exc.issues])


def _site(args: argparse.Namespace, cfg: Any) -> Any:
    from rover_tui.nav.site import DEFAULT_SITE, load_site

    if getattr(args, "site", None):
        return load_site(args.site)
    if cfg.site_file is None:
        return DEFAULT_SITE
    try:
        return load_site(cfg.site_file)
    except ConfigError as exc:
        raise _from_config(exc, cfg, "site") from None


def _key(args: argparse.Namespace, cfg: Any, *, required: bool,
         default: Path | None = None) -> bytes | None:
    """The link key: --key-file, else the config's link.key_file, else ``default``."""
    from rover_tui.link.hostlink_auth import load_key_file

    path = args.key_file or cfg.link.key_file or default
    if path is None:
        if required:
            raise ConfigError(Issue("no link key: set link.key_file in the config or pass "
                                    "--key-file", field="link.key_file"))
        return None
    try:
        return load_key_file(path)
    except ConfigError as exc:
        if args.key_file or cfg.link.key_file is None:
            raise
        raise _from_config(exc, cfg, "link.key_file") from None


@contextlib.contextmanager
def _run_log_errors(path: str | Path | None, cfg: Any, args: argparse.Namespace
                    ) -> Iterator[None]:
    """Around the start-up step that opens the run log, its only file: an ``OSError`` is the
    log's, named with where it was set (``--log`` or the config's line)."""
    try:
        yield
    except OSError as exc:
        if path is None:
            raise
        reason = exc.strerror or str(exc)
        if exc.filename is not None and str(exc.filename) != str(path):
            reason = f"{exc.filename}: {reason}"  # e.g. its folder cannot be made
        where = " (--log)" if getattr(args, "log", None) else _named_by(cfg, "log.path")
        raise RoverError(f"{path}: cannot write the run log: {reason}{where}") from None


# -- hardware -----------------------------------------------------------------------------
def _hardware(args: argparse.Namespace) -> int:
    from rover_tui.link.hostlink_auth import new_boot_id
    from rover_tui.link.transport import Backoff, PolledLink
    from rover_tui.rover.core import RoverCore
    from rover_tui.rover.motors import make_motors
    from rover_tui.rover.realtime import PortWatch, RealtimeLoop
    from rover_tui.rover.runlog import RunLog, utc_now
    from rover_tui.rover.sdnotify import SdNotify

    cfg = _rover_config(args)
    site = _site(args, cfg)
    key = _key(args, cfg, required=True)
    assert key is not None
    _warn_about_key(args.key_file or cfg.link.key_file, key)
    boot = new_boot_id()
    log = None
    clock = time.monotonic
    # The motors first: a set-up that fails (no PWM overlay, no permission) is a one-line
    # error that leaves no run log behind (systemd would otherwise leave one per restart).
    motors = make_motors(cfg.motors, cfg.safety.watchdog_s)
    now = clock()
    log_path = _log_path(cfg, boot)
    try:
        with _run_log_errors(log_path, cfg, args):
            if log_path is not None:
                log = RunLog(log_path)
            core = RoverCore(cfg, site, key, boot_id=boot, start_s=now, log=log)
            core.write_header(now, config=cfg.source, argv=sys.argv[1:], utc=utc_now())
    except BaseException:
        motors.close()
        raise

    def report(text: str) -> None:
        print(f"{PROG}: {text}", file=sys.stderr, flush=True)

    ports = {}
    for port, name, dev in (("rcm", "rcm", cfg.rcm), ("imu", "imu", cfg.imu),
                            ("host", "xbee", cfg.xbee)):  # people know the host as the xbee
        watch = PortWatch(core, name, dev.url, clock, report, device=port != "host",
                          backoff=Backoff(max_s=PORT_RETRY_MAX_S))
        ports[port] = PolledLink(dev.url, watch.on_state, baudrate=dev.baud,
                                 backoff=watch.backoff, opener=watch.opener)
    systemd = SdNotify()  # Type=notify and WatchdogSec in deploy/rover-runner.service
    loop = RealtimeLoop(core, ports, motors, control_hz=cfg.control_hz, clock=clock,
                        on_tick=systemd.alive)

    def on_signal(name: str) -> None:
        report(f"stopping ({name}): motors off, log closed")  # the journal says why
        systemd.send("STOPPING=1")
        loop.stop(name)

    _on_signals(on_signal)
    print(f"{PROG}: boot {boot:016x}; rcm {cfg.rcm.url}, imu {cfg.imu.url}, xbee "
          f"{cfg.xbee.url} ({cfg.xbee.mode}); log {log.path if log else 'off'}", flush=True)
    systemd.send(f"READY=1\nSTATUS=boot {boot:016x}")
    try:
        loop.run()
    finally:
        for link in ports.values():
            link.close()
        systemd.close()
    return 0


def _log_path(cfg: Any, boot: int) -> str | None:
    """The config's run log path for this boot (``{boot}``: the boot id in hex)."""
    return None if cfg.log.path is None else str(cfg.log.path).replace("{boot}", f"{boot:016x}")


def _warn_about_key(path: str | Path | None, key: bytes) -> None:
    """The link key authenticates the operator: say so when it is the public development
    key, or when every user of the rover can read it."""
    from rover_tui.link.hostlink_auth import DEV_KEY_FILE, load_key_file

    warning = ""
    with contextlib.suppress(RoverError):
        if key == load_key_file(DEV_KEY_FILE):
            warning = ("the link key is the public development key: anyone can command "
                       "this rover; make one with `openssl rand -hex 32` (deploy/README.md)")
    if not warning and path is not None:
        with contextlib.suppress(OSError):
            mode = os.stat(path).st_mode
            if mode & 0o004:
                warning = (f"link key file {path} is readable by every user "
                           f"(mode {mode & 0o777:o}); chmod 0640 it")
    if warning:
        print(f"{PROG}: warning: {warning}", file=sys.stderr, flush=True)


def _check(args: argparse.Namespace) -> int:
    """``--check``: what a start would stop at, all of it, and what it would find missing."""
    from rover_tui.rover.preflight import hardware_problems

    cfg = _rover_config(args)  # its own problems: all of them, exit 2
    issues: list[Issue] = []
    site = key = None
    try:
        site = _site(args, cfg)
    except ConfigError as exc:
        issues += exc.issues
    try:
        key = _key(args, cfg, required=True)
    except ConfigError as exc:
        issues += exc.issues
    if issues:
        return _fail(issues)
    assert site is not None and key is not None
    _warn_about_key(cfg.link.key_file, key)
    problems = hardware_problems(cfg, _log_path(cfg, 0))
    for line in problems:
        print(f"{PROG}: not ready: {line}", file=sys.stderr)
    if problems:
        return 1
    print(f"{PROG}: ready: {cfg.source}: site {site.name!r} ({len(site.anchors)} anchors); "
          f"rcm {cfg.rcm.url}, imu {cfg.imu.url}, xbee {cfg.xbee.url}; motors "
          f"{cfg.motors.driver}; log {cfg.log.path or 'off'}")
    return 0


def _motors_off(args: argparse.Namespace) -> int:
    from rover_tui.rover.motors import motors_off

    cfg = _rover_config(args)
    for line in motors_off(cfg.motors):
        print(f"{PROG}: {line}", flush=True)
    return 0


# -- simulation ---------------------------------------------------------------------------
def _sim(args: argparse.Namespace) -> int:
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
        _warn_about_starts(sim, mission, cfg)
        key = _key(args, cfg, required=False)
        speed = None if args.speed is None or math.isinf(args.speed) else args.speed
        return _sim_mission(cfg, site, sim, mission, key, log_path, speed, args)
    if args.start is not None and not site.contains(args.start.x_m, args.start.y_m):
        from rover_tui.sim.config import start_outside_message

        return _fail(f"--start: {start_outside_message(args.start.x_m, args.start.y_m, site)}")
    from rover_tui.link.hostlink_auth import DEV_KEY_FILE

    key = _key(args, cfg, required=True, default=DEV_KEY_FILE)
    assert key is not None
    speed = 1.0 if args.speed is None else args.speed
    if math.isinf(speed):
        return _fail("--speed max needs --mission: a served rover runs at a paced speed")
    return _sim_serve(cfg, site, sim, key, log_path, speed, args)


def _warn_about_starts(sim: Any, mission: Any, cfg: Any) -> None:
    """A sim config's start far from the mission's: the rover will refuse START (after the
    operator's retries), which the user most likely did not mean."""
    from rover_tui.rover.config import executor_params

    a, b = sim.start, mission.start
    if a is None or b is None:
        return
    off_m = math.hypot(a.x_m - b.x_m, a.y_m - b.y_m)
    limit_m = executor_params(cfg).start_tolerance_m
    if off_m > limit_m:
        print(f"{PROG}: warning: the sim config's start ({a.x_m * 100:.0f}, {a.y_m * 100:.0f}) cm "
              f"is {off_m * 100:.0f} cm from the mission's start ({b.x_m * 100:.0f}, "
              f"{b.y_m * 100:.0f}) cm: the rover will refuse START (limit "
              f"{limit_m * 100:.0f} cm); leave the sim config's start out to start there",
              file=sys.stderr, flush=True)


def _build(args: argparse.Namespace, site: Any, sim: Any, cfg: Any, log_path: Path | None,
           **kw: Any) -> Any:
    """``simrun.build``, whose only file is the run log: an OSError names the log."""
    from rover_tui.rover.simrun import build

    with _run_log_errors(log_path, cfg, args):
        return build(site, sim, cfg, log_path=log_path, **kw)


def _sim_mission(cfg: Any, site: Any, sim: Any, mission: Any, key: bytes | None,
                 log_path: Path | None, speed: float | None, args: argparse.Namespace) -> int:
    from rover_tui.rover.simrun import summary

    run = _build(args, site, sim, cfg, log_path, mission=mission, key=key, speed=speed)
    _on_signals(run.loop.stop)
    wall0, cpu0 = time.monotonic(), time.process_time()
    run.loop.run(run.limit_s)
    result = summary(run, wall_s=time.monotonic() - wall0, cpu_s=time.process_time() - cpu0)
    print(json.dumps(result), flush=True)
    return 0 if result["status"] == "completed" else 1


def _sim_serve(cfg: Any, site: Any, sim: Any, key: bytes, log_path: Path | None,
               speed: float, args: argparse.Namespace) -> int:
    from rover_tui.rover.hostports import PtyHostPort, TcpHostPort

    port: TcpHostPort | PtyHostPort
    port = PtyHostPort() if args.serve == "pty" else TcpHostPort(args.host, args.port)
    try:
        run = _build(args, site, sim, cfg, log_path, key=key, speed=speed, host_port=port,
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
