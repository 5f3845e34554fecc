"""Mission benchmark: every mission over many seeds in simulation, and the runner's own cost.

    .venv/bin/python bench/missions.py            # 20 seeds, ~30 s realtime runs
    .venv/bin/python bench/missions.py --quick    # 3 seeds, ~10 s realtime runs
    .venv/bin/python bench/missions.py --variants # where the runner's CPU goes (~6 min)
    .venv/bin/python bench/missions.py --lean     # both parts at 5 Hz control and
                                                  # telemetry, a 0.4 s motor watchdog,
                                                  # fine ticks from 0.6 s before a stop

Part 1 (accuracy and speed): each mission in missions/ with the default sim config
(``SimConfig(seed=k)``) through the whole runner (``rover.simrun``: RoverCore, SimLoop, the
in-process operator uploading and starting the mission over the link bytes), as fast as
the CPU allows. Per mission and overall: median and 95th percentile of the stop error
(truth at the end of each forward leg vs its target), of the cross-track RMSE (truth vs
the planned segments) and of the turn error (truth heading at the end of each turn vs the
planned heading, absolute), and the speed-up over real time (simulated time / wall time
and / CPU time of this process).

Part 2 (runner cost, as on the BeagleBone): the runner in hardware mode (``rover-runner
--config``) in its own process, the simulated RCM (PII 5) and MTi (100 Hz) served on
pseudo-terminals by the simulator's pty bridge (``python -m rover_tui.sim.cli``) in
another process, the motors written to a fake sysfs tree the bridge mirrors into the
world, and this process as the operator on a third pty (transparent XBee). A ~30 s
straight mission; the runner's CPU (the scheduler's per-thread sums from /proc) over the
mission's wall time is its share of one core; the bar takes the median of three such runs
(one with ``--quick``). With it, from the run log: control
ticks/s and ranges/s in that window. For comparison: a 40 cm square (four stops and four
turns, where the executor asks for 50 Hz ticks), the straight mission with
``ranging.schedule: reply`` (a request on every reply, the radio's rate, one more wake-up
per range; the default ``tick`` sends one per control tick), and with the simulator in the
runner's process (``--sim --speed realtime``). Also the runner's start-up time (spawn to
first heartbeat on the link) and peak RSS (VmHWM), and what a wake-up costs on this machine
at this hour (an empty 50 Hz ``select`` loop's CPU): with Part 1's simulation speed (warm
Python), the yardstick for comparing runs made at different hours of a VM that drifts.

Bars (PASS/FAIL, exit status 1 if any fails): median stop error <= 1.0 cm, p95 <= 2.5 cm,
cross-track RMSE <= 2 cm, turn error <= 1.5 deg, simulation >= 200x real time, runner CPU
in real time <= 1 % of one core. The machine and its load are printed: figures on a
shared machine are noisy, so CPU time (not wall time) is what is compared.

``--variants`` (diagnosis, no bars): the CPU of an empty 50 Hz ``select`` loop in this
interpreter (the floor under any Python loop at that rate), then Part 2's runner at
control 10, 20 and 50 Hz, with the IMU at 100 and 50 Hz, idle (no mission; with and
without the telemetry and range streams), and alone on a CPU (the bridge and the operator
on the other), with that CPU idle between ticks or kept awake by a ``SCHED_IDLE`` busy loop
(the difference: what waking an idle vCPU costs, the hypervisor's share), in alternating
rounds (a VM's run-to-run noise is ~20 %: compare medians of alternating runs, never one
pair); then the pages of memory the runner touches per tick (root only; in all and by
mapping: Python objects, malloc heap, each library's code and data) and the extra CPU a
page costs when it is touched cold, right after a sleep: a large part of why a tick after a
100 ms sleep costs several times what the same work costs in the simulator's warm loop.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import select
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rover_tui.link.hostlink import TelemetryFlags, plan_id_of
from rover_tui.link.hostlink_auth import load_key_file
from rover_tui.link.hostlink_session import (
    CommandAcked,
    HostEndpoint,
    TelemetryReceived,
    UploadSucceeded,
)
from rover_tui.nav.mission import encode_plan, load_mission, parse_mission
from rover_tui.nav.site import DEFAULT_SITE
from rover_tui.nav.types import OperatorCommand, RunState
from rover_tui.rover.config import RoverConfig, parse_config
from rover_tui.rover.hostports import PtyHostPort
from rover_tui.rover.runlog import read_log
from rover_tui.rover.simrun import build, summary
from rover_tui.sim.config import SimConfig

KEY_FILE = ROOT / "configs" / "dev-link.key"
CLK_TCK = os.sysconf("SC_CLK_TCK")


def machine() -> str:
    name = platform.processor()
    if not name:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                name = line.split(":", 1)[1].strip()
                break
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    return (f"machine: {name}, {os.cpu_count()} cores, {platform.platform()}, python "
            f"{platform.python_version()}; load average {load}")


def pct(values: list[float], q: float) -> float:
    if not values:
        return math.nan
    s = sorted(values)
    k = (len(s) - 1) * q
    lo, hi = math.floor(k), math.ceil(k)
    return s[lo] + (s[hi] - s[lo]) * (k - lo)


# -- part 1 ---------------------------------------------------------------------------------
LEAN_CONFIG = "control_hz: 5\nsafety: {watchdog_s: 0.4}\nexecutor: {fine_horizon_s: 0.6}\n"
LEAN_TELEMETRY_HZ = 5  # link.telemetry_hz: Part 2 writes the link section itself
"""``--lean``: the lightest loop the config allows with a watchdog to match (docs/runner-cpu.md):
control and telemetry at 5 Hz, the motor watchdog at 0.4 s (the issue asks 0.2 s), and the
executor's 50 Hz ticks from 0.6 s before a stop (0.25 s by default): with half the ranges
while cruising the estimate needs the fine ticks' ranges longer."""


def lean_rover() -> RoverConfig:
    """Part 1's rover config for ``--lean`` (Part 2 passes the same keys to the runner)."""
    return parse_config(f"{LEAN_CONFIG}link: {{telemetry_hz: {LEAN_TELEMETRY_HZ}}}\n")


def run_seeds(seeds: int, rover: RoverConfig | None = None
              ) -> tuple[dict[str, dict[str, list[float]]], list[str]]:
    rows: dict[str, dict[str, list[float]]] = {}
    failures: list[str] = []
    for path in sorted((ROOT / "missions").glob("*.yaml")):
        m = load_mission(path, DEFAULT_SITE)
        acc: dict[str, list[float]] = {k: [] for k in
                                       ("stop", "xt", "turn", "sim", "wall", "cpu")}
        for seed in range(seeds):
            run = build(DEFAULT_SITE, SimConfig(seed=seed), rover or RoverConfig(), mission=m)
            w0, c0 = time.perf_counter(), time.process_time()
            run.loop.run(run.limit_s)
            s = summary(run, wall_s=time.perf_counter() - w0, cpu_s=time.process_time() - c0)
            if s["status"] != "completed":
                failures.append(f"{path.stem} seed {seed}: {s['status']} ({s.get('fault')})")
            acc["stop"] += s["stop_errors_cm"]
            acc["turn"] += [abs(h) for h in s["heading_errors_deg"]]
            if s["cross_track_rmse_cm"] is not None:
                acc["xt"].append(s["cross_track_rmse_cm"])
            acc["sim"].append(s["sim_time_s"])
            acc["wall"].append(s["wall_time_s"])
            acc["cpu"].append(s["cpu_time_s"])
            print(f"  {path.stem:14s} seed {seed:2d}: {s['status']:9s} stops "
                  f"{s['stop_errors_cm']} turns {s['heading_errors_deg']} "
                  f"x{s['sim_time_s'] / max(s['cpu_time_s'], 1e-9):.0f}", flush=True)
        rows[path.stem] = acc
    return rows, failures


def table(rows: dict[str, dict[str, list[float]]]) -> dict[str, float]:
    head = (f"{'mission':15s} {'runs':>4s} {'stop cm med':>11s} {'p95':>6s} "
            f"{'xtrack cm med':>13s} {'p95':>6s} {'turn deg med':>12s} {'p95':>6s} "
            f"{'sim/wall':>9s} {'sim/cpu':>8s}")
    print(head)
    print("-" * len(head))
    allv: dict[str, list[float]] = {k: [] for k in ("stop", "xt", "turn", "sim", "wall", "cpu")}
    for name, acc in [*rows.items(), ("ALL", allv)]:
        if name != "ALL":
            for k in allv:
                allv[k] += acc[k]
        runs = len(acc["sim"])
        sw = sum(acc["sim"]) / max(sum(acc["wall"]), 1e-9)
        sc = sum(acc["sim"]) / max(sum(acc["cpu"]), 1e-9)

        def f(k: str, q: float, acc: dict[str, list[float]] = acc) -> str:
            v = pct(acc[k], q)
            return "-" if math.isnan(v) else f"{v:.2f}"

        print(f"{name:15s} {runs:4d} {f('stop', .5):>11s} {f('stop', .95):>6s} "
              f"{f('xt', .5):>13s} {f('xt', .95):>6s} {f('turn', .5):>12s} "
              f"{f('turn', .95):>6s} {sw:8.0f}x {sc:7.0f}x")
    return {"stop_med": pct(allv["stop"], .5), "stop_p95": pct(allv["stop"], .95),
            "xt_med": pct(allv["xt"], .5), "xt_p95": pct(allv["xt"], .95),
            "turn_med": pct(allv["turn"], .5), "turn_p95": pct(allv["turn"], .95),
            "sim_cpu": sum(allv["sim"]) / max(sum(allv["cpu"]), 1e-9),
            "sim_wall": sum(allv["sim"]) / max(sum(allv["wall"]), 1e-9)}


# -- part 2 ---------------------------------------------------------------------------------
def proc_cpu_s(pid: int) -> float:
    """CPU time of the process's live threads (the runner's live as long as it does): the
    scheduler's nanosecond sums (``/proc/PID/task/*/schedstat``), else utime + stime from
    ``/proc/PID/stat``, which count in 10 ms clock ticks (±0.07 % of a core over a 15 s
    window)."""
    try:
        return sum(int((t / "schedstat").read_text().split()[0])
                   for t in Path(f"/proc/{pid}/task").iterdir()) / 1e9
    except (OSError, ValueError, IndexError):
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / CLK_TCK  # utime, stime


def proc_hwm_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024.0
    return math.nan


def log_rates(path: Path, span_s: float) -> tuple[float, float]:
    """Ranges and control ticks per second in the ``span_s`` after the run log's START
    (NaN without a log or a START)."""
    if not path.exists():
        return math.nan, math.nan
    log = read_log(path)  # the runner is still writing: a torn last line is fine
    start = next((r["t"] for r in log.of_kind("op") if r.get("cmd") == "START"), None)
    if start is None:
        return math.nan, math.nan

    def rate(kind: str) -> float:
        return sum(1 for r in log.of_kind(kind) if start <= r["t"] <= start + span_s) / span_s

    return rate("rng"), rate("tick")


def mission_text(seconds: float, turns: bool = False) -> str:
    start = "name: bench\nstart: {x_cm: -150, y_cm: 200, heading_deg: 0}\nsteps:\n"
    if turns:  # a 40 cm square, counter-clockwise: ~4 x (6 s forward + 4 s turning)
        return start + "  - forward: 40\n  - turn: 90\n" * 4
    cm = max(20, round(7.0 * seconds))  # 7 cm/s
    return start + f"  - forward: {cm}\n"


class PageProbe:
    """Pages of memory a process touches in 0.1 s windows (about one control tick): clears
    the kernel's referenced bits (``/proc/PID/clear_refs``, needs root) and counts them again
    (``Referenced`` in ``smaps``, per mapping) a window later, from 2 s into the run, 20
    times. A cold page costs a TLB walk and cache misses after each sleep: on the dev VM
    ~0.3 us each (``--variants``), so this count explains much of a tick's cost. A lower
    bound where the kernel runs DAMON, which clears the bits of the pages it samples too
    (a few per cent of them on the dev VM's AMD host).
    ``by_mapping``: the pages per window by what they are (``_mapping_name``)."""

    WINDOW_S = 0.1

    def __init__(self, pid: int) -> None:
        self.pid = pid
        self.counts: list[int] = []
        self.by_mapping: dict[str, int] = {}  # summed over the windows
        self._cleared_s: float | None = None
        self.error = ""

    def step(self, t_s: float) -> None:
        if self.error or len(self.counts) >= 20 or t_s < 2.0:
            return
        try:
            if self._cleared_s is None:
                Path(f"/proc/{self.pid}/clear_refs").write_text("1")
                self._cleared_s = t_s
            elif t_s >= self._cleared_s + self.WINDOW_S:
                page_kb = os.sysconf("SC_PAGE_SIZE") // 1024
                total, name = 0, ""
                for line in Path(f"/proc/{self.pid}/smaps").read_text().splitlines():
                    if line.startswith("Referenced:"):
                        n = int(line.split()[1]) // page_kb
                        total += n
                        self.by_mapping[name] = self.by_mapping.get(name, 0) + n
                    elif line[:1] in "0123456789abcdef" and "-" in line.split(" ", 1)[0]:
                        name = _mapping_name(line)
                self.counts.append(total)
                self._cleared_s = None
        except OSError as e:
            self.error = str(e)

    def median(self) -> float:
        return statistics.median(self.counts) if self.counts else math.nan

    def breakdown(self) -> list[tuple[str, float]]:
        """(mapping, pages per window), most first."""
        n = max(1, len(self.counts))
        return sorted(((k, v / n) for k, v in self.by_mapping.items()), key=lambda kv: -kv[1])


def _mapping_name(header: str) -> str:
    """A smaps mapping header as what it holds: "[anon]" (pymalloc's arenas: Python
    objects), "[heap]" (malloc: code objects, large dicts and lists), "[stack]", or the
    file's name with " code" for an executable mapping."""
    parts = header.split()
    name = os.path.basename(parts[5]) if len(parts) > 5 else "[anon]"
    return f"{name} code" if "x" in parts[1] else name


class CpuPinning:
    """The runner alone on the last CPU, the bridge and this process on the others; with
    ``spin``, a busy loop at ``SCHED_IDLE`` on the runner's CPU that runs only when the
    runner does not, so the vCPU never halts between ticks (a diagnosis: it burns a core)."""

    def __init__(self, runner_pid: int, bridge_pid: int, spin: bool) -> None:
        cpus = sorted(os.sched_getaffinity(0))
        if len(cpus) < 2:
            raise RuntimeError("pinning the runner alone needs two CPUs")
        self._mine = set(cpus)
        alone, others = cpus[-1], set(cpus[:-1])
        os.sched_setaffinity(runner_pid, {alone})
        os.sched_setaffinity(bridge_pid, others)
        os.sched_setaffinity(0, others)
        self._spinner = subprocess.Popen([sys.executable, "-c", (
            f"import os\nos.sched_setaffinity(0, {{{alone}}})\n"
            "os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))\n"
            "while True:\n    pass")]) if spin else None

    def close(self) -> None:
        if self._spinner is not None:
            self._spinner.kill()
            self._spinner.wait()
        os.sched_setaffinity(0, self._mine)


class Operator:
    """This process as the operator's TUI, on a pty (the runner's XBee)."""

    def __init__(self, port: PtyHostPort, plan: bytes, upload: bool = True) -> None:
        self.port, self.plan, self.upload = port, plan, upload
        self.ep = HostEndpoint(load_key_file(KEY_FILE), counter_offset=1024)
        self.t0 = time.monotonic()
        self.phase = "wait"
        self.first_heartbeat_s: float | None = None
        self.started_s: float | None = None
        self.ended_s: float | None = None
        self.state: RunState | None = None

    def step(self, timeout: float) -> None:
        now = time.monotonic() - self.t0
        ready, _, _ = select.select([self.port.fileno()], [], [], timeout)
        events = self.ep.receive(self.port.read_available(), now) if ready else []
        events += self.ep.poll(now)
        if self.ep.ready and self.first_heartbeat_s is None:
            self.first_heartbeat_s = time.monotonic()
        for ev in events:
            if isinstance(ev, UploadSucceeded):
                self.phase = "uploaded"
            elif isinstance(ev, TelemetryReceived):
                tm = ev.telemetry
                self.state = tm.state
                ok = TelemetryFlags.POSITION_VALID | TelemetryFlags.IMU_OK
                if self.phase == "uploaded" and tm.flags & ok == ok:
                    self.ep.command(OperatorCommand.START, now, plan_id=plan_id_of(self.plan))
                    self.phase = "starting"
                elif self.phase == "running" and tm.state is not RunState.RUNNING:
                    self.ended_s = time.monotonic()
                    self.phase = "done"
            elif isinstance(ev, CommandAcked) and ev.command is OperatorCommand.START:
                if ev.accepted:
                    self.phase, self.started_s = "running", time.monotonic()
                else:
                    self.phase = "uploaded"
        if self.phase == "wait" and self.ep.ready and self.upload:
            self.ep.upload(self.plan, now)
            self.phase = "uploading"
        for frame in self.ep.outgoing():
            self.port.write(frame)


def split_process_cost(seconds: float, runner_prefix: tuple[str, ...] = (),
                       extra_config: str = "", imu_rate_hz: int = 100,
                       turns: bool = False, idle: bool = False,
                       link_extra: str = "", pages: bool = False,
                       cpu_alone: str = "",
                       on_window: Callable[[str, int], None] | None = None,
                       slack_s: float = 60.0) -> dict[str, float]:
    """The runner alone (hardware mode) against the pty bridge in another process.
    ``runner_prefix``: interpreter options for the runner (e.g. ``-m cProfile -o F``);
    ``extra_config``: more rover config YAML (e.g. ``control_hz: 20``); ``turns``: a
    small square instead of one straight leg (turns and stops: more fine ticks);
    ``idle``: no mission, ``seconds`` of the runner waiting with its devices streaming
    and the host connected; ``link_extra``: more ``link:`` keys (``, telemetry_hz: 0``);
    ``pages``: also count the memory pages the runner touches per tick (``PageProbe``; it
    disturbs the runner's CPU figure); ``cpu_alone``: "pinned" puts the runner alone on the
    last CPU (the bridge and this process on the others), "awake" also keeps that CPU from
    idling between ticks (``CpuPinning``'s spinner), so the difference is what waking an idle vCPU
    costs the runner. ``on_window(edge, pid)``: called with "start" and "end" (and the
    runner's pid) where the measured window starts and ends (``bench/runner_work.py``
    counts the runner's instructions in it); ``slack_s``: how long the bridge and this
    process wait beyond the mission for the runner's start-up (longer under valgrind)."""
    plan = encode_plan(parse_mission(mission_text(seconds, turns)))
    with tempfile.TemporaryDirectory(prefix="rover-bench-") as tmp:
        d = Path(tmp)
        bridge = subprocess.Popen(
            [sys.executable, "-m", "rover_tui.sim.cli", "--sysfs", str(d / "sysfs"),
             "--link-dir", str(d / "links"), "--start=-150,200,0",
             "--duration", str(seconds + slack_s)], cwd=ROOT, stdout=subprocess.PIPE, text=True)
        paths: dict[str, str] = {}
        while len(paths) < 3 and bridge.stdout is not None:
            line = bridge.stdout.readline()
            if not line:
                raise RuntimeError("the pty bridge exited")
            name, _, path = line.strip().partition(": ")
            paths[name] = path
        host = PtyHostPort()
        cfg = d / "rover.yaml"
        cfg.write_text(
            f"site: {ROOT / 'sites/default.yaml'}\n"
            f"devices:\n  rcm: {{url: {paths['rcm']}}}\n"
            f"  imu: {{url: {paths['imu']}, rate_hz: {imu_rate_hz}}}\n"
            f"  xbee: {{url: {host.path}}}\n"
            f"link: {{key_file: {KEY_FILE}{link_extra}}}\n"
            f"motors: {{sysfs_root: {paths['sysfs']}}}\n"
            f"log: {{path: {d / 'run.jsonl'}}}\n{extra_config}")
        t_spawn = time.monotonic()
        runner_cmd = runner_prefix or ("-m", "rover_tui.rover.cli")
        err = (d / "runner.err").open("w")  # its warnings (the dev key) only if it fails
        runner = subprocess.Popen([sys.executable, *runner_cmd, "--config", str(cfg)], cwd=ROOT,
                                  stdout=subprocess.DEVNULL, stderr=err)
        op = Operator(host, plan, upload=not idle)
        probe = PageProbe(runner.pid) if pages else None
        pin = CpuPinning(runner.pid, bridge.pid, spin=cpu_alone == "awake") if cpu_alone \
            else None
        cpu0 = wall0 = math.nan

        def window_starts() -> tuple[float, float]:
            if on_window is not None:
                on_window("start", runner.pid)
            return proc_cpu_s(runner.pid), time.monotonic()

        try:
            deadline = time.monotonic() + seconds + slack_s
            while op.phase != "done" and time.monotonic() < deadline:
                op.step(0.02)
                if idle and op.first_heartbeat_s is not None:
                    if math.isnan(cpu0) and time.monotonic() > op.first_heartbeat_s + 2.0:
                        cpu0, wall0 = window_starts()
                    if time.monotonic() > wall0 + seconds:
                        break
                if op.phase == "running" and math.isnan(cpu0):
                    cpu0, wall0 = window_starts()
                if probe is not None and not math.isnan(cpu0):
                    probe.step(time.monotonic() - wall0)
            cpu1, wall1 = proc_cpu_s(runner.pid), time.monotonic()
            if on_window is not None and not math.isnan(cpu0):
                on_window("end", runner.pid)
            hwm = proc_hwm_mb(runner.pid)
            ranges_s, ticks_s = log_rates(d / "run.jsonl", wall1 - wall0)
        finally:
            if pin is not None:
                pin.close()
            runner.terminate()
            runner.wait(20)
            err.close()
            if runner.returncode != 0:
                sys.stderr.write((d / "runner.err").read_text())
            bridge.terminate()
            bridge.wait(20)
            host.close()
        if math.isnan(cpu0):
            raise RuntimeError(f"the mission did not start (operator phase {op.phase})")
        startup = (op.first_heartbeat_s or math.nan) - t_spawn
        span = wall1 - wall0
        return {"cpu_pct": 100.0 * (cpu1 - cpu0) / span, "wall_s": span,
                "ranges_s": ranges_s, "ticks_s": ticks_s,
                "startup_s": startup, "rss_mb": hwm, "completed": float(op.phase == "done"),
                "runner_exit": float(runner.returncode),
                **({"pages_per_tick": probe.median(),
                    **{f"pages {k}": v for k, v in probe.breakdown()}}
                   if probe is not None else {})}


def in_process_cost(seconds: float, rover: RoverConfig | None = None) -> dict[str, float]:
    m = parse_mission(mission_text(seconds))
    run = build(DEFAULT_SITE, SimConfig(seed=1), rover or RoverConfig(), mission=m, speed=1.0)
    w0, c0 = time.monotonic(), time.process_time()
    run.loop.run(run.limit_s)
    w, c = time.monotonic() - w0, time.process_time() - c0
    return {"cpu_pct": 100.0 * c / w, "wall_s": w,
            "status": 1.0 if run.client is not None and run.client.status == "completed" else 0.0}


def idle_loop_cpu_pct(seconds: float = 10.0, hz: float = 50.0) -> float:
    """CPU share of a loop that only sleeps in select() ``hz`` times a second."""
    code = ("import select,time,resource\n"
            f"end=time.monotonic()+{seconds}; nxt=time.monotonic()\n"
            "r0=resource.getrusage(resource.RUSAGE_SELF)\n"
            "while time.monotonic()<end:\n"
            f"    nxt+={1.0 / hz}; select.select([],[],[],max(0.0,nxt-time.monotonic()))\n"
            "r=resource.getrusage(resource.RUSAGE_SELF)\n"
            "print(r.ru_utime+r.ru_stime-r0.ru_utime-r0.ru_stime)")
    return 100.0 * _python_prints(code) / seconds


def _python_prints(code: str, *argv: object) -> float:
    """The number a fresh interpreter running ``code`` (with ``argv``) prints."""
    out = subprocess.run([sys.executable, "-c", code, *map(str, argv)], capture_output=True,
                         text=True, check=True)
    return float(out.stdout)


def cold_page_cost_us(pages: int = 2000, wakeups: int = 50) -> float:
    """Extra CPU per distinct page touched right after a 10 Hz ``select`` sleep: a loop that
    reads one byte of each of ``pages`` pages per wake-up, against one that reads as many
    bytes of one page (the difference over ``pages``, in us)."""
    code = ("import mmap,select,sys,time,resource\n"
            "n,k,w=int(sys.argv[1]),int(sys.argv[2]),int(sys.argv[3])\n"
            "m=mmap.mmap(-1,64<<20)\n"
            "for i in range(0,64<<20,4096): m[i]=1\n"
            "idx=[(j*7*4096)%(64<<20) if n else (j*64)%4096 for j in range(k)]\n"
            "nxt=time.monotonic(); r0=resource.getrusage(resource.RUSAGE_SELF)\n"
            "for _ in range(w):\n"
            "    nxt+=0.1; select.select([],[],[],max(0.0,nxt-time.monotonic()))\n"
            "    s=sum(m[i] for i in idx)\n"
            "r=resource.getrusage(resource.RUSAGE_SELF)\n"
            "print((r.ru_utime+r.ru_stime-r0.ru_utime-r0.ru_stime)/w)")
    spread, one = _python_prints(code, 1, pages, wakeups), _python_prints(code, 0, pages, wakeups)
    return 1e6 * (spread - one) / pages


def variants(seconds: float = 12.0, rounds: int = 3) -> int:
    print(machine())
    print(f"\nempty 50 Hz select loop: {idle_loop_cpu_pct():.2f} % of one core")
    cases: dict[str, dict[str, Any]] = {
        "control 10 Hz, IMU 100 Hz": {},
        "control 20 Hz, IMU 100 Hz": {"extra_config": "control_hz: 20\n"},
        "control 50 Hz, IMU 100 Hz": {"extra_config": "control_hz: 50\n"},
        "control 10 Hz, IMU 50 Hz": {"imu_rate_hz": 50},
        "idle (no mission)": {"idle": True},
        "idle, no telemetry/ranges": {"idle": True,
                                      "link_extra": ", telemetry_hz: 0, ranges_hz: 0"},
    }
    if len(os.sched_getaffinity(0)) >= 2:
        cases["alone on a CPU"] = {"cpu_alone": "pinned"}
        cases["alone on a CPU kept awake"] = {"cpu_alone": "awake"}
    got: dict[str, list[float]] = {name: [] for name in cases}
    for _ in range(rounds):
        for name, kw in cases.items():
            got[name].append(split_process_cost(seconds, **kw)["cpu_pct"])
    print(f"runner alone, ~{seconds:.0f} s mission (or idle), {rounds} alternating rounds "
          "(% of one core):")
    for name, values in got.items():
        runs = ", ".join(f"{v:.2f}" for v in values)
        print(f"  {name:28s} median {statistics.median(values):5.2f}   ({runs})")
    probe = split_process_cost(seconds, pages=True)
    print(f"pages the runner touches per 0.1 s of a mission (~1 tick; needs root): "
          f"{probe['pages_per_tick']:.0f}; a cold page costs "
          f"{cold_page_cost_us():.2f} us more than a warm one here; by mapping:")
    top = [(k[len("pages "):], v) for k, v in probe.items() if k.startswith("pages ")][:8]
    print("  " + ", ".join(f"{name} {n:.0f}" for name, n in top))
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="3 seeds, 10 s realtime runs")
    ap.add_argument("--seeds", type=int, help="seeds per mission (default 20, quick 3)")
    ap.add_argument("--variants", action="store_true",
                    help="only where the runner's CPU goes: idle loop, control/IMU rates")
    ap.add_argument("--lean", action="store_true",
                    help="both parts with control and telemetry at 5 Hz, a 0.4 s motor "
                         "watchdog and fine ticks from 0.6 s before a stop (an option: the "
                         "issue's watchdog is 0.2 s)")
    args = ap.parse_args()
    if args.variants:
        return variants()
    seeds = args.seeds or (3 if args.quick else 20)
    seconds = 10.0 if args.quick else 30.0
    extra, link, rover = "", "", None
    if args.lean:
        extra, link = LEAN_CONFIG, f", telemetry_hz: {LEAN_TELEMETRY_HZ}"
        rover = lean_rover()
    print(machine())
    if args.lean:
        print(f"--lean: {extra.strip().replace(chr(10), '; ')}; "
              f"link: {{telemetry_hz: {LEAN_TELEMETRY_HZ}}}")
    print(f"\nPart 1: {seeds} seeds per mission, default sim config, --speed max")
    rows, failures = run_seeds(seeds, rover)
    print()
    agg = table(rows)
    print(f"\nPart 2: runner cost in --speed realtime, PII 5, IMU 100 Hz, ~{seconds:.0f} s "
          "mission")
    # The bar's figure: the median of three runs. This VM's figure moves ~15 % from one
    # run to the next and more over an hour; one run is not a measurement.
    straight = sorted((split_process_cost(seconds, extra_config=extra, link_extra=link)
                       for _ in range(1 if args.quick else 3)), key=lambda r: r["cpu_pct"])
    split = straight[len(straight) // 2]
    square = split_process_cost(seconds, turns=True, extra_config=extra, link_extra=link)
    reply = split_process_cost(seconds, extra_config=extra + "ranging: {schedule: reply}\n",
                               link_extra=link)
    inproc = in_process_cost(seconds, rover)
    floor = idle_loop_cpu_pct(5.0 if args.quick else 10.0)
    print(f"  runner alone (hardware mode, devices on ptys in another process): "
          f"{split['cpu_pct']:.2f} % of one core over {split['wall_s']:.1f} s; "
          f"start-up (spawn to first heartbeat) {split['startup_s']:.2f} s; "
          f"peak RSS {split['rss_mb']:.1f} MB; {split['ticks_s']:.1f} ticks/s, "
          f"{split['ranges_s']:.1f} ranges/s")
    if len(straight) > 1:
        runs = ", ".join(f"{r['cpu_pct']:.2f}" for r in straight)
        print(f"  (the median of {len(straight)} runs: {runs} %)")
    print(f"  the same on a 40 cm square (4 stops, 4 turns: more fine ticks): "
          f"{square['cpu_pct']:.2f} % of one core over {square['wall_s']:.1f} s; "
          f"{square['ticks_s']:.1f} ticks/s, {square['ranges_s']:.1f} ranges/s")
    print(f"  the same with ranging.schedule: reply: "
          f"{reply['cpu_pct']:.2f} % of one core, {reply['ranges_s']:.1f} ranges/s")
    print(f"  runner + simulator in one process (--sim --speed realtime): "
          f"{inproc['cpu_pct']:.2f} % of one core over {inproc['wall_s']:.1f} s")
    print(f"  this hour's floor: an empty 50 Hz select loop costs {floor:.2f} % of one core "
          "(a wake-up's price on this machine now; Part 1's sim/cpu is its warm speed)")
    print(f"  {machine()}")
    bars = [
        ("median stop error <= 1.0 cm", agg["stop_med"] <= 1.0, f"{agg['stop_med']:.2f} cm"),
        ("p95 stop error <= 2.5 cm", agg["stop_p95"] <= 2.5, f"{agg['stop_p95']:.2f} cm"),
        ("cross-track RMSE <= 2 cm (p95)", agg["xt_p95"] <= 2.0, f"{agg['xt_p95']:.2f} cm"),
        ("turn error <= 1.5 deg (p95)", agg["turn_p95"] <= 1.5, f"{agg['turn_p95']:.2f} deg"),
        ("simulation >= 200x real time (CPU)", agg["sim_cpu"] >= 200, f"{agg['sim_cpu']:.0f}x"),
        ("runner CPU in real time <= 1 % of a core", split["cpu_pct"] <= 1.0,
         f"{split['cpu_pct']:.2f} %"),
        ("every run completed", not failures, f"{len(failures)} failed"),
    ]
    print()
    for text, ok, value in bars:
        print(f"  {'PASS' if ok else 'FAIL'}  {text}: {value}")
    for f in failures:
        print(f"  failed run: {f}")
    print(json.dumps({"part1": agg, "split": split, "split_runs": straight,
                      "split_square": square, "split_reply": reply, "in_process": inproc,
                      "empty_select_50hz_pct": floor}))
    return 0 if all(ok for _, ok, _ in bars) else 1


if __name__ == "__main__":
    raise SystemExit(main())
