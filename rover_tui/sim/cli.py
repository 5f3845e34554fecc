"""``rover-sim``: serve the simulated RCM and MTi on pseudo-terminals for another process.

    rover-sim [--config sim-configs/default.yaml] [--site sites/x.yaml]
              [--start X_CM,Y_CM,HEADING_DEG] [--sysfs DIR] [--link-dir DIR]
              [--duration S] [--trace FILE]

Prints ``rcm: /dev/pts/N`` and ``imu: /dev/pts/M`` (and ``sysfs: DIR``), then runs in real
time until Ctrl-C or ``--duration``; ``--trace`` writes the truth trace as JSON at the end.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import threading
from collections.abc import Sequence

from rover_tui.errors import ConfigError
from rover_tui.nav.site import DEFAULT_SITE, load_site
from rover_tui.nav.types import Pose2D
from rover_tui.sim.config import SimConfig, load_sim_config
from rover_tui.sim.pty_bridge import serve_on_ptys
from rover_tui.sim.trace import SERVED_TRACE_S


def _start(text: str) -> Pose2D:
    try:
        x_cm, y_cm, heading_deg = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected X_CM,Y_CM,HEADING_DEG (e.g. 0,100,90); got {text!r}"
        ) from None
    return Pose2D(x_cm / 100.0, y_cm / 100.0, math.radians(heading_deg))


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="rover-sim", description=__doc__.split("\n")[0])
    parser.add_argument("--config", help="sim config YAML (default: built-in defaults)")
    parser.add_argument("--site", help="site YAML (default: the thesis triangle)")
    parser.add_argument("--start", type=_start, help="start pose X_CM,Y_CM,HEADING_DEG")
    parser.add_argument("--sysfs", help="fake sysfs root to mirror motor PWM from")
    parser.add_argument("--link-dir", help="publish rcm/imu symlinks here (follow cable pulls)")
    parser.add_argument("--duration", type=float, help="stop after this many seconds")
    parser.add_argument("--trace", help="write the truth trace (JSON) here at the end")
    args = parser.parse_args(argv)
    try:
        site = load_site(args.site) if args.site else DEFAULT_SITE
        config = load_sim_config(args.config, site) if args.config else SimConfig()
    except ConfigError as exc:
        print(f"rover-sim: {exc}", file=sys.stderr)
        return 2
    # The whole truth trace only when it is to be written: a bridge may run for days.
    bridge = serve_on_ptys(config, site, args.start, sysfs_root=args.sysfs,
                           link_dir=args.link_dir,
                           trace_keep_s=None if args.trace else SERVED_TRACE_S)
    done = threading.Event()
    try:
        done.wait(args.duration)
    except KeyboardInterrupt:
        pass
    finally:
        bridge.stop()
    if args.trace:
        with open(args.trace, "w", encoding="utf-8") as f:
            json.dump(bridge.rig.trace.to_rows(), f)
    if bridge.error is not None:
        print(f"rover-sim: bridge failed: {bridge.error!r}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
