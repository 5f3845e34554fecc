"""Missions: the YAML an operator writes, its frozen model, its plan and its radio bytes.

This package owns everything between the text typed in the TUI and the list of absolute
targets the executor follows:

- ``parse_mission`` / ``load_mission`` / ``validate``: YAML (cm, degrees, seconds) to a
  frozen ``Mission`` (SI inside), reporting *every* problem with file, line, step and field.
  Line numbers come from ``yaml.compose``'s node marks, so they are exact.
- ``dump_mission``: the model back to YAML (the TUI's structured editor writes this).
- ``plan_path``: the thesis algorithm's ``decompose`` (section 5.2, lines 1-3): the steps
  become ``Leg``s with absolute site-frame targets, so errors do not accumulate from step
  to step and the TUI can draw the path before it is run.
- ``encode_plan`` / ``decode_plan``: the canonical bytes that travel over the XBee; their
  CRC-32 is the plan id (``plan_id``).

Values are quantised when a model is built (0.1 mm, 0.001 deg, 1 ms, 0.1 mm/s), so YAML,
bytes and model round-trip exactly and the same mission always gives the same plan id.

It is pure: no files except in ``load_mission``, no clocks, no site import (any object with
a ``boundary_m`` polygon will do).

Modules (import from ``rover_tui.nav.mission``; the split is an implementation detail):

* ``model``       - limits, quantisation, the steps and the frozen ``Mission``;
* ``plan``        - ``plan_path`` (decomposition into ``Leg``s) and the path checks;
* ``checks``      - per-field limit checks and ``check_mission``;
* ``yaml_parser`` - the node-tree walker that reports every issue with its line;
* ``yaml_io``     - ``validate`` / ``parse_mission`` / ``load_mission`` / ``dump_mission``;
* ``plan_codec``  - ``encode_plan`` / ``decode_plan`` and ``plan_id``.
"""

from __future__ import annotations

from rover_tui.nav.mission.checks import (
    check_mission,
)
from rover_tui.nav.mission.model import (
    DEFAULT_SPEED_M_S,
    GOTO_MIN_TURN_RAD,
    MAX_COORD_CM,
    MAX_DESCRIPTION_CHARS,
    MAX_FORWARD_CM,
    MAX_HEADING_DEG,
    MAX_NAME_CHARS,
    MAX_SPEED_CM_S,
    MAX_STEPS,
    MAX_TURN_DEG,
    MAX_WAIT_S,
    MIN_FORWARD_CM,
    MIN_SPEED_CM_S,
    MIN_TURN_DEG,
    Forward,
    Goto,
    Mission,
    SiteLike,
    Step,
    Turn,
    Wait,
)
from rover_tui.nav.mission.plan import (
    Leg,
    LegKind,
    Plan,
    path_issues,
    plan_path,
)
from rover_tui.nav.mission.plan_codec import (
    PLAN_MAGIC,
    PLAN_VERSION,
    decode_plan,
    encode_plan,
    plan_id,
)
from rover_tui.nav.mission.yaml_io import (
    dump_mission,
    load_mission,
    parse_mission,
    validate,
)

__all__ = [
    "DEFAULT_SPEED_M_S",
    "GOTO_MIN_TURN_RAD",
    "MAX_COORD_CM",
    "MAX_DESCRIPTION_CHARS",
    "MAX_FORWARD_CM",
    "MAX_HEADING_DEG",
    "MAX_NAME_CHARS",
    "MAX_SPEED_CM_S",
    "MAX_STEPS",
    "MAX_TURN_DEG",
    "MAX_WAIT_S",
    "MIN_FORWARD_CM",
    "MIN_SPEED_CM_S",
    "MIN_TURN_DEG",
    "PLAN_MAGIC",
    "PLAN_VERSION",
    "Forward",
    "Goto",
    "Leg",
    "LegKind",
    "Mission",
    "Plan",
    "SiteLike",
    "Step",
    "Turn",
    "Wait",
    "check_mission",
    "decode_plan",
    "dump_mission",
    "encode_plan",
    "load_mission",
    "parse_mission",
    "path_issues",
    "plan_id",
    "plan_path",
    "validate",
]
