"""A simulated mission stopped before it ended (SIGINT/SIGTERM): its summary and exit code."""

from __future__ import annotations

import json
import signal
import threading
import time

import pytest

from rover_tui.nav.site import DEFAULT_SITE
from rover_tui.rover.cli import main
from rover_tui.rover.config import RoverConfig
from rover_tui.rover.simrun import build, summary
from rover_tui.sim.config import SimConfig
from tests.rover.helpers import KEY, MISSIONS, mission, run_mission


def test_a_stopped_run_is_aborted_at_its_sim_time_not_a_timeout() -> None:
    run, s = run_mission("straight-3m", 1,
                         on_tick=lambda r, t: r.loop.stop("signal") if t >= 1.5 else None)
    assert run.loop.stopped and run.client is not None and not run.client.finished
    assert s["status"] == "aborted" and s["sim_time_s"] == pytest.approx(1.5)
    assert s["fault"] == "stopped at 1.5 s of simulated time (signal)"


def test_a_run_that_ended_on_its_own_is_not_stopped() -> None:
    run, s = run_mission("straight-3m", 1, until_s=3.0)  # the caller's limit: not a stop
    assert not run.loop.stopped and s["status"] == "fault"
    limit = f"{run.limit_s:.0f}"
    assert s["fault"] == ("did not finish within 3.0 s of simulated time "
                          f"(the mission's limit is {limit} s)")
    run, s = run_mission("straight-3m", 1)
    run.loop.stop()  # a signal after the end changes nothing
    assert s["status"] == "completed" == summary(run, wall_s=0, cpu_s=0)["status"]


@pytest.mark.timeout(60)  # without sliced pacing, 1e-9 sleeps for years after the signal
@pytest.mark.parametrize("signum, speed", [(signal.SIGTERM, "1e-9"), (signal.SIGINT, "0.01"),
                                           (signal.SIGINT, "realtime")])
def test_a_signal_stops_a_paced_mission_at_once(capsys: pytest.CaptureFixture[str],
                                                signum: signal.Signals, speed: str) -> None:
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    done = threading.Event()
    sent: list[float] = []

    def send() -> None:
        # once the runner's handler is in and it is pacing; again if that was too soon
        while signal.getsignal(signum) is before[signum] and not done.is_set():
            time.sleep(0.01)
        while not done.wait(0.3):
            sent.append(time.monotonic())
            signal.pthread_kill(threading.main_thread().ident or 0, signum)

    sender = threading.Thread(target=send, daemon=True)
    sender.start()
    try:
        code = main(["--sim", "--mission", str(MISSIONS / "straight-3m.yaml"), "--seed", "1",
                     "--speed", speed])
    finally:
        done.set()
        sender.join(5)
        for s, handler in before.items():
            signal.signal(s, handler)
    ended = time.monotonic()
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert code == 1 and result["status"] == "aborted", result
    assert result["fault"].startswith("stopped at ") and "s of simulated time" in result["fault"]
    assert result["fault"].endswith(f"({signum.name})")
    assert sent and ended - sent[0] < 1.0  # heard within a pacing slice (and some load)


def test_a_stop_before_the_run_starts_is_not_lost() -> None:
    # A signal between installing the handler and run(): the run must end at once.
    run = build(DEFAULT_SITE, SimConfig(seed=1), RoverConfig(), mission=mission("straight-3m"),
                key=KEY)
    run.loop.stop("SIGTERM")
    run.loop.run(run.limit_s, close=False)
    assert run.loop.stopped and run.rig.now_s < 0.5
    run.loop.run(2.0, close=False)  # the stop was used up: a later run runs
    assert not run.loop.stopped and run.rig.now_s >= 2.0
