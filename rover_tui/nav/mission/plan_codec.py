"""Mission plan bytes: the canonical encoding that travels over the XBee, and the plan id.

This module owns ``encode_plan`` / ``decode_plan`` (fixed-point integers, exact and
canonical, no float text) and ``plan_id``, the CRC-32 of those bytes that the link and the
executor use to name a plan. Decoded plans go through ``check_mission``, so bytes from the
radio meet the same limits as YAML from an operator.
"""

from __future__ import annotations

import math
import struct
import zlib

from rover_tui.errors import Issue, MissionError
from rover_tui.nav.mission.checks import check_mission
from rover_tui.nav.mission.model import (
    _DEG_SCALE,
    _M_S_SCALE,
    _M_SCALE,
    _S_SCALE,
    Forward,
    Goto,
    Mission,
    Step,
    Turn,
    Wait,
)
from rover_tui.nav.types import Pose2D

PLAN_MAGIC = b"RM"
PLAN_VERSION = 1


# --- Radio bytes ----------------------------------------------------------------------
# Plan encoding v1, big-endian, fixed-point integers (exact, canonical, no float text):
#   "RM" magic, u8 version, u8 flags (bit0 start, bit1 default speed), u8 name length,
#   name UTF-8, [start: i32 x, i32 y (0.1 mm), i32 heading (0.001 deg)],
#   [u16 default speed (0.1 mm/s)], u16 step count, then per step u8 tag
#   (low nibble kind, bit7 speed present) and its fields:
#   forward u32 distance (0.1 mm) [u16 speed]; turn i32 angle (0.001 deg);
#   wait u32 duration (ms); goto i32 x, i32 y (0.1 mm) [u16 speed].
# The description stays on the operator side: the plan id identifies the motion.
_HEAD = struct.Struct(">BBB")  # after the magic: version, flags, name length
_START = struct.Struct(">iii")
_U16 = struct.Struct(">H")
_U32 = struct.Struct(">I")
_I32 = struct.Struct(">i")
_GOTO = struct.Struct(">ii")
_TAG_FORWARD, _TAG_TURN, _TAG_WAIT, _TAG_GOTO = 1, 2, 3, 4
_TAG_SPEED = 0x80
_FLAG_START, _FLAG_SPEED = 0x01, 0x02


def _count(value: float, scale: int) -> int:
    return round(value * scale)


def _angle_count(angle_rad: float) -> int:
    return round(math.degrees(angle_rad) * _DEG_SCALE)


def encode_plan(mission: Mission) -> bytes:
    """The canonical bytes of ``mission`` (see the layout above); raises ``MissionError``
    for a mission that does not pass ``check_mission``."""
    issues = check_mission(mission)
    if issues:
        raise MissionError(issues)
    name = mission.name.encode("utf-8")
    if len(name) > 255:
        raise MissionError(Issue("name: more than 255 bytes of UTF-8", field="name"))
    flags = (_FLAG_START if mission.start is not None else 0) | (
        _FLAG_SPEED if mission.speed_m_s is not None else 0
    )
    out = bytearray(PLAN_MAGIC + _HEAD.pack(PLAN_VERSION, flags, len(name)))
    out += name
    if mission.start is not None:
        s = mission.start
        out += _START.pack(
            _count(s.x_m, _M_SCALE), _count(s.y_m, _M_SCALE), _angle_count(s.heading_rad)
        )
    if mission.speed_m_s is not None:
        out += _U16.pack(_count(mission.speed_m_s, _M_S_SCALE))
    out += _U16.pack(len(mission.steps))
    for step in mission.steps:
        if isinstance(step, Forward):
            out.append(_TAG_FORWARD | (_TAG_SPEED if step.speed_m_s is not None else 0))
            out += _U32.pack(_count(step.distance_m, _M_SCALE))
        elif isinstance(step, Turn):
            out.append(_TAG_TURN)
            out += _I32.pack(_angle_count(step.angle_rad))
        elif isinstance(step, Wait):
            out.append(_TAG_WAIT)
            out += _U32.pack(_count(step.duration_s, _S_SCALE))
        else:
            out.append(_TAG_GOTO | (_TAG_SPEED if step.speed_m_s is not None else 0))
            out += _GOTO.pack(_count(step.x_m, _M_SCALE), _count(step.y_m, _M_SCALE))
        speed = getattr(step, "speed_m_s", None)
        if speed is not None:
            out += _U16.pack(_count(speed, _M_S_SCALE))
    return bytes(out)


def plan_id(mission: Mission) -> int:
    """CRC-32 of ``encode_plan(mission)``: what the link and the executor call the plan."""
    return zlib.crc32(encode_plan(mission))


class _Reader:
    def __init__(self, data: bytes) -> None:
        self.data = data
        self.pos = 0

    def take(self, fmt: struct.Struct, what: str) -> tuple[int, ...]:
        """Integer fields of ``fmt`` (every format here is integers only)."""
        values = fmt.unpack(self.raw(fmt.size, what))
        return tuple(int(v) for v in values)

    def raw(self, n: int, what: str) -> bytes:
        end = self.pos + n
        if end > len(self.data):
            raise _bad(
                f"truncated at byte {len(self.data)}: {what} needs "
                f"{end - len(self.data)} more bytes"
            )
        chunk = self.data[self.pos : end]
        self.pos = end
        return chunk


_PLAN_FILE = "<plan bytes>"


def _bad(reason: str) -> MissionError:
    return MissionError(Issue(f"bad plan bytes: {reason}", file=_PLAN_FILE))


def decode_plan(data: bytes) -> Mission:
    """The mission in ``data``; raises ``MissionError`` with the reason on bad bytes."""
    r = _Reader(bytes(data))
    magic = r.raw(len(PLAN_MAGIC), "the magic")
    if magic != PLAN_MAGIC:
        raise _bad(f"magic {magic!r} is not {PLAN_MAGIC!r}: not a mission plan")
    version, flags, name_len = r.take(_HEAD, "the header")
    if version != PLAN_VERSION:
        raise _bad(
            f"unsupported encoding version {version} (this build reads version {PLAN_VERSION})"
        )
    if flags & ~(_FLAG_START | _FLAG_SPEED):
        raise _bad(f"unknown flags 0x{flags:02x} at byte 3")
    try:
        name = r.raw(name_len, "the name").decode("utf-8")
    except UnicodeDecodeError as exc:
        raise _bad(f"the name is not UTF-8 ({exc.reason})") from exc
    start = None
    if flags & _FLAG_START:
        x, y, h = r.take(_START, "the start pose")
        start = Pose2D(x / _M_SCALE, y / _M_SCALE, math.radians(h / _DEG_SCALE))
    speed = r.take(_U16, "the default speed")[0] / _M_S_SCALE if flags & _FLAG_SPEED else None
    (count,) = r.take(_U16, "the step count")
    steps: list[Step] = []
    for n in range(1, count + 1):
        at = r.pos
        (tag,) = r.raw(1, f"step {n}")
        kind, has_speed = tag & 0x7F, bool(tag & _TAG_SPEED)
        if kind not in (_TAG_FORWARD, _TAG_TURN, _TAG_WAIT, _TAG_GOTO):
            raise _bad(f"byte {at}: unknown step tag 0x{tag:02x} in step {n}")
        if has_speed and kind not in (_TAG_FORWARD, _TAG_GOTO):
            raise _bad(f"byte {at}: step {n} is a turn or wait but carries a speed")
        step: Step
        if kind == _TAG_FORWARD:
            distance = r.take(_U32, f"step {n}")[0] / _M_SCALE
            step_speed = r.take(_U16, f"step {n}'s speed")[0] / _M_S_SCALE if has_speed else None
            step = Forward(distance, step_speed)
        elif kind == _TAG_TURN:
            step = Turn(math.radians(r.take(_I32, f"step {n}")[0] / _DEG_SCALE))
        elif kind == _TAG_WAIT:
            step = Wait(r.take(_U32, f"step {n}")[0] / _S_SCALE)
        else:
            gx, gy = r.take(_GOTO, f"step {n}")
            step_speed = r.take(_U16, f"step {n}'s speed")[0] / _M_S_SCALE if has_speed else None
            step = Goto(gx / _M_SCALE, gy / _M_SCALE, step_speed)
        steps.append(step)
    if r.pos != len(data):
        raise _bad(f"{len(data) - r.pos} unexpected bytes after the last step (at byte {r.pos})")
    mission = Mission(name, start, tuple(steps), "", _PLAN_FILE, speed)
    issues = check_mission(mission)
    if issues:
        raise MissionError(
            [
                Issue(f"bad plan bytes: {i.message}", i.file, i.line, i.column, i.step, i.field)
                for i in issues
            ]
        )
    return mission
