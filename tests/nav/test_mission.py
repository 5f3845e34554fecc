"""Mission YAML: parsing, every validation message, decomposition, YAML and byte round trips."""

from __future__ import annotations

import dataclasses
import math
import zlib
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from rover_tui.errors import ConfigError, Issue, MissionError
from rover_tui.nav.mission import (
    MAX_FORWARD_CM,
    MAX_SPEED_CM_S,
    MAX_STEPS,
    MAX_TURN_DEG,
    MAX_WAIT_S,
    Forward,
    Goto,
    LegKind,
    Mission,
    Turn,
    Wait,
    check_mission,
    decode_plan,
    dump_mission,
    encode_plan,
    load_mission,
    parse_mission,
    plan_id,
    plan_path,
    validate,
)
from rover_tui.nav.types import Pose2D

MISSIONS = sorted((Path(__file__).parents[2] / "missions").glob("*.yaml"))


@dataclasses.dataclass(frozen=True)
class LabSite:
    """Test double of nav.site.DEFAULT_SITE: the 6 x 6 m lab, x in [-3, 3], y in [-1, 5] m."""

    boundary_m: tuple[tuple[float, float], ...] = (
        (-3.0, -1.0),
        (3.0, -1.0),
        (3.0, 5.0),
        (-3.0, 5.0),
    )


LAB = LabSite()


def issues_of(text: str, site: LabSite | None = LAB) -> list[Issue]:
    return validate(text, "m.yaml", site)


# --- the simple form -------------------------------------------------------------------
def test_simple_mission_parses_to_si() -> None:
    m = parse_mission(
        "name: sq\nstart: {x_cm: 10, y_cm: -20, heading_deg: 90}\nsteps:\n"
        "  - forward: 100\n  - turn: -45\n  - wait: 2.5\n",
        "sq.yaml",
    )
    assert m.name == "sq" and m.source_file == "sq.yaml"
    assert m.start == Pose2D(0.1, -0.2, math.pi / 2)
    assert m.steps == (Forward(1.0), Turn(math.radians(-45)), Wait(2.5))
    assert [s.line for s in m.steps] == [4, 5, 6]


def test_options_defaults_goto_and_description() -> None:
    m = parse_mission(
        "name: g\ndescription: visits a point\nspeed_cm_s: 6\nsteps:\n"
        "  - {forward: 50, speed_cm_s: 5}\n  - goto: {x_cm: 100, y_cm: 250}\n"
        "  - {goto: {x_cm: 0, y_cm: 0}, speed_cm_s: 4.5}\n"
    )
    assert m.description == "visits a point" and m.speed_m_s == pytest.approx(0.06)
    assert m.start is None
    assert m.steps == (Forward(0.5, 0.05), Goto(1.0, 2.5), Goto(0.0, 0.0, 0.045))


def test_models_are_frozen_and_quantised() -> None:
    f = Forward(0.123456789)
    assert f.distance_m == 0.1235  # 0.1 mm
    assert Turn(math.radians(90.00049)).angle_rad == math.radians(90.0)
    assert Wait(1.00049).duration_s == 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        f.distance_m = 2.0  # type: ignore[misc]
    m = Mission("x", Pose2D(0, 0, math.radians(-180)), [Forward(1.0)])  # type: ignore[arg-type]
    assert m.steps == (Forward(1.0),) and m.start is not None and m.start.heading_rad == math.pi


def test_source_lines_and_file_do_not_affect_equality() -> None:
    assert Forward(1.0, line=3) == Forward(1.0, line=9)
    assert Mission("a", None, (Wait(1),), source_file="x") == Mission("a", None, (Wait(1),))


@pytest.mark.parametrize("path", MISSIONS, ids=lambda p: p.name)
def test_every_example_mission_validates_against_the_lab(path: Path) -> None:
    m = load_mission(path, LAB)
    plan = plan_path(m, site=LAB)
    assert m.start is not None, "examples start at a known pose so they can be checked"
    duration_s = sum(
        leg.distance_m / leg.speed_m_s for leg in plan.legs if leg.kind is LegKind.FORWARD
    )
    duration_s += sum(leg.duration_s for leg in plan.legs)
    assert duration_s < 180, "keep examples to a few minutes at 7 cm/s"
    assert parse_mission(dump_mission(m)) == m
    assert decode_plan(encode_plan(m)) == dataclasses.replace(m, description="")


def test_examples_cover_the_step_kinds() -> None:
    names = {p.stem for p in MISSIONS}
    assert {"square-1m", "straight-3m", "l-shape", "zigzag", "goto-and-wait"} <= names
    kinds = {type(s) for p in MISSIONS for s in load_mission(p).steps}
    assert kinds == {Forward, Turn, Wait, Goto}


def test_examples_validate_against_the_real_default_site() -> None:
    site_module = pytest.importorskip("rover_tui.nav.site")
    for path in MISSIONS:
        assert validate(path.read_text(), str(path), site_module.DEFAULT_SITE) == []


# --- every kind of error: file, line, step, field --------------------------------------
HEAD = "name: t\nstart: {x_cm: 0, y_cm: 0, heading_deg: 0}\nsteps:\n"

ERROR_CASES = [
    # (id, yaml, line, step, field, words in the message)
    ("unknown-step-key", HEAD + "  - forwrd: 100\n", 4, 1, "forwrd", "did you mean 'forward'"),
    ("unknown-top-key", "name: t\nspeed: 5\nsteps:\n  - wait: 1\n", 2, None, "speed", "speed_cm_s"),
    (
        "unknown-start-key",
        "name: t\nstart: {x_cm: 0, y_cm: 0, heading: 0}\nsteps:\n  - wait: 1\n",
        2,
        None,
        "heading",
        "heading_deg",
    ),
    ("right-hint", HEAD + "  - right: 90\n", 4, 1, "right", "turn: -90"),
    (
        "text-not-number",
        HEAD + "  - forward: ten\n",
        4,
        1,
        "forward",
        "forward: expected a number of cm, got 'ten'",
    ),
    ("unit-in-value", HEAD + "  - turn: 90deg\n", 4, 1, "turn", "write the number alone"),
    ("quoted-number", HEAD + "  - wait: '3'\n", 4, 1, "wait", "remove the quotes"),
    ("bool-not-number", HEAD + "  - forward: yes\n", 4, 1, "forward", "yes/no"),
    ("missing-value", HEAD + "  - forward:\n", 4, 1, "forward", "got nothing"),
    ("infinite", HEAD + "  - wait: .inf\n", 4, 1, "wait", "finite"),
    ("forward-zero", HEAD + "  - forward: 0\n", 4, 1, "forward", "does nothing"),
    ("forward-negative", HEAD + "  - forward: -50\n", 4, 1, "forward", "only drives forward"),
    ("forward-too-long", HEAD + "  - forward: 2500\n", 4, 1, "forward", "2000 cm"),
    ("turn-zero", HEAD + "  - turn: 0\n", 4, 1, "turn", "does nothing"),
    ("turn-too-big", HEAD + "  - turn: 450\n", 4, 1, "turn", "use 90"),
    # Whole turns: not "use 0", which is refused as doing nothing.
    ("turn-two-spins", HEAD + "  - turn: 720\n", 4, 1, "turn", "use 360 for one spin, or remove"),
    ("turn-two-spins-cw", HEAD + "  - turn: -720.2\n", 4, 1, "turn", "use -360 for one spin"),
    ("turn-too-big-cw", HEAD + "  - turn: -540\n", 4, 1, "turn", "; use 180"),
    ("wait-zero", HEAD + "  - wait: 0\n", 4, 1, "wait", "positive"),
    ("wait-too-long", HEAD + "  - wait: 7200\n", 4, 1, "wait", "1 h"),
    ("speed-too-fast", HEAD + "  - {forward: 10, speed_cm_s: 40}\n", 4, 1, "speed_cm_s", "15 cm/s"),
    (
        "speed-on-turn",
        HEAD + "  - {turn: 90, speed_cm_s: 5}\n",
        4,
        1,
        "speed_cm_s",
        "does not apply to turn",
    ),
    ("two-actions", HEAD + "  - {forward: 10, turn: 90}\n", 4, 1, "turn", "own '- ' line"),
    ("no-action", HEAD + "  - {speed_cm_s: 5}\n", 4, 1, None, "no action"),
    ("missing-colon", HEAD + "  - forward 100\n", 4, 1, None, "'forward: 100'"),
    ("goto-missing-y", HEAD + "  - goto: {x_cm: 10}\n", 4, 1, "y_cm", "missing 'y_cm'"),
    (
        "goto-here",
        HEAD + "  - forward: 50\n  - goto: {x_cm: 50, y_cm: 0}\n",
        5,
        2,
        "goto",
        "already is",
    ),
    (
        "leaves-site",
        HEAD + "  - turn: 90\n  - forward: 600\n",
        5,
        2,
        "forward",
        "leaves the site near (0, 501) cm",
    ),
    (
        "goto-leaves-site",
        HEAD + "  - goto: {x_cm: 400, y_cm: 0}\n",
        4,
        1,
        "goto",
        "leaves the site",
    ),
    (
        "start-outside",
        "name: t\nstart: {x_cm: 500, y_cm: 0, heading_deg: 0}\nsteps:\n  - wait: 1\n",
        2,
        None,
        "start",
        "outside the site",
    ),
    (
        "start-missing-heading",
        "name: t\nstart: {x_cm: 0, y_cm: 0}\nsteps:\n  - wait: 1\n",
        2,
        None,
        "heading_deg",
        "counter-clockwise",
    ),
    (
        "duplicate-key",
        "name: t\nname: u\nsteps:\n  - wait: 1\n",
        2,
        None,
        "name",
        "first given on line 1",
    ),
    ("empty-steps", "name: t\nsteps: []\n", 2, None, "steps", "empty"),
    ("no-steps-key", "name: t\n", 1, None, "steps", "missing 'steps'"),
    ("no-name", "steps:\n  - wait: 1\n", 1, None, "name", "missing 'name'"),
    ("steps-not-list", "name: t\nsteps: {forward: 1}\n", 2, None, "steps", "expected a list"),
    ("syntax", "name: t\nsteps:\n  - {forward: 1\n", 4, None, None, "YAML syntax error"),
    ("tab", "name: t\nsteps:\n\t- forward: 1\n", 3, None, None, "not tabs"),
    ("bad-char", "name: t\x07\nsteps:\n  - wait: 1\n", 1, None, None, "not allowed"),
    ("top-is-list", "- forward: 100\n", 1, None, None, "forget 'name:'"),
]


@pytest.mark.parametrize(
    ("text", "line", "step", "field", "words"),
    [c[1:] for c in ERROR_CASES],
    ids=[c[0] for c in ERROR_CASES],
)
def test_each_error_names_file_line_step_and_field(
    text: str, line: int | None, step: int | None, field: str | None, words: str
) -> None:
    issues = issues_of(text)
    assert issues, "expected an issue"
    matching = [i for i in issues if words in i.message]
    assert matching, [str(i) for i in issues]
    issue = matching[0]
    assert issue.file == "m.yaml"
    assert (issue.line, issue.step, issue.field) == (line, step, field), str(issue)
    with pytest.raises(MissionError) as info:
        parse_mission(text, "m.yaml", LAB)
    assert issue in info.value.issues
    assert words in str(info.value)


def test_every_issue_is_reported_not_just_the_first() -> None:
    text = (
        HEAD
        + "  - forwrd: 100\n  - forward: ten\n  - turn: 0\n  - wait: -1\n"
        + "  - {turn: 90, speed_cm_s: 3}\n"
    )
    issues = issues_of(text)
    assert [(i.line, i.step) for i in issues] == [(4, 1), (5, 2), (6, 3), (7, 4), (8, 5)]


def test_path_of_the_valid_prefix_is_still_checked() -> None:
    # A typo in step 3 must not hide that step 2 leaves the site.
    issues = issues_of(HEAD + "  - turn: 90\n  - forward: 800\n  - forwrd: 1\n")
    assert {(i.step, i.field) for i in issues} == {(2, "forward"), (3, "forwrd")}


def test_too_many_steps() -> None:
    text = "name: t\nsteps:\n" + "  - wait: 1\n" * (MAX_STEPS + 1)
    assert any("more than the 200 allowed" in i.message for i in issues_of(text))


def test_without_start_only_certain_path_problems_are_reported() -> None:
    text = "name: t\nsteps:\n  - forward: 5000\n"
    assert [i.field for i in issues_of(text)] == ["forward"]  # the limit, not the site
    ok = (
        "name: t\nsteps:\n  - forward: 1000\n"
        "  - goto: {x_cm: 100, y_cm: 0}\n  - goto: {x_cm: 100, y_cm: 0}\n"
    )
    issues = issues_of(ok)
    assert [(i.step, i.field) for i in issues] == [(3, "goto")] and "already is" in issues[
        0
    ].message
    assert [i.step for i in issues_of("name: t\nsteps:\n  - goto: {x_cm: 900, y_cm: 0}\n")] == [1]


def test_empty_text_and_comments_only() -> None:
    for text in ("", "# nothing yet\n"):
        (issue,) = issues_of(text)
        assert "empty" in issue.message


def test_load_mission_reports_unreadable_files(tmp_path: Path) -> None:
    with pytest.raises(MissionError, match="cannot read"):
        load_mission(tmp_path / "missing.yaml")
    bad = tmp_path / "latin1.yaml"
    bad.write_bytes(b"name: caf\xe9\nsteps:\n  - wait: 1\n")
    with pytest.raises(MissionError, match="cannot read"):
        load_mission(bad)


@given(st.text(max_size=200))
def test_validate_never_raises_on_any_text(text: str) -> None:
    for issue in validate(text, "fuzz.yaml", LAB):
        assert isinstance(issue, Issue) and issue.file == "fuzz.yaml"


YAMLISH = st.lists(
    st.sampled_from(
        [
            "name: x\n",
            "steps:\n",
            "  - forward: 10\n",
            "  - turn: 90\n",
            "  - goto: {x_cm: 1, y_cm: 2}\n",
            "  - {forward: 3, speed_cm_s: 4}\n",
            "start: {x_cm: 0, y_cm: 0, heading_deg: 0}\n",
            "  - wait:\n",
            "- ",
            ": ",
            "[",
            "{",
            "&a ",
            "*a ",
            "!!str ",
            "!foo ",
            "'",
            '"',
            "\t",
            "#",
            "1e3",
            "-",
            "?",
        ]
    ),
    max_size=12,
).map("".join)


@given(YAMLISH)
def test_validate_never_raises_on_yaml_fragments(text: str) -> None:
    validate(text, "fuzz.yaml", LAB)


def test_deep_nesting_is_an_issue_not_a_crash() -> None:
    (issue,) = validate("[" * 5000, "deep.yaml")
    assert "YAML" in issue.message


# --- decomposition ---------------------------------------------------------------------
def test_square_decomposes_into_absolute_targets() -> None:
    plan = plan_path(load_mission(MISSIONS[[p.stem for p in MISSIONS].index("square-1m")]))
    kinds = [leg.kind for leg in plan.legs]
    assert kinds == [LegKind.FORWARD, LegKind.TURN] * 4
    corners = [(round(x, 9), round(y, 9)) for x, y in plan.waypoints_m()]
    assert corners == [(0, 0), (1, 0), (1, 1), (0, 1), (0, 0)]
    assert [round(math.degrees(leg.end.heading_rad)) for leg in plan.legs[1::2]] == [
        90,
        180,
        -90,
        0,
    ]
    assert plan.total_distance_m == pytest.approx(4.0)
    assert all(leg.start == prev.end for prev, leg in zip(plan.legs, plan.legs[1:], strict=False))
    assert [leg.step_index for leg in plan.legs] == list(range(8))


def test_goto_is_a_turn_towards_the_point_then_a_forward() -> None:
    m = parse_mission(
        "name: g\nstart: {x_cm: 0, y_cm: 0, heading_deg: 0}\nsteps:\n"
        "  - goto: {x_cm: 0, y_cm: 100}\n  - goto: {x_cm: 0, y_cm: 200}\n"
    )
    legs = plan_path(m).legs
    assert [leg.kind for leg in legs] == [LegKind.TURN, LegKind.FORWARD, LegKind.FORWARD]
    assert legs[0].turn_rad == pytest.approx(math.pi / 2)
    assert legs[1].distance_m == pytest.approx(1.0) and legs[1].end == Pose2D(0.0, 1.0, math.pi / 2)
    assert legs[2].step_index == 1  # already facing the point: no turn leg


def test_turns_keep_their_direction_and_size() -> None:
    m = parse_mission(
        "name: t\nstart: {x_cm: 0, y_cm: 0, heading_deg: 170}\nsteps:\n"
        "  - turn: 270\n  - turn: -360\n"
    )
    a, b = plan_path(m).legs
    assert a.turn_rad == pytest.approx(math.radians(270))
    assert math.degrees(a.end.heading_rad) == pytest.approx(80.0)
    assert b.turn_rad == pytest.approx(-2 * math.pi) and b.end.heading_rad == pytest.approx(
        a.end.heading_rad
    )


def test_speeds_resolve_step_then_mission_then_default() -> None:
    m = parse_mission(
        "name: s\nstart: {x_cm: 0, y_cm: 0, heading_deg: 0}\nspeed_cm_s: 5\nsteps:\n"
        "  - forward: 10\n  - {forward: 10, speed_cm_s: 3}\n"
    )
    assert [leg.speed_m_s for leg in plan_path(m).legs] == [0.05, 0.03]
    bare = dataclasses.replace(m, speed_m_s=None)
    assert [leg.speed_m_s for leg in plan_path(bare).legs] == [0.07, 0.03]
    assert plan_path(bare, default_speed_m_s=0.04).legs[0].speed_m_s == 0.04
    with pytest.raises(ConfigError, match="default_speed_m_s"):
        plan_path(bare, default_speed_m_s=0.0)


def test_start_comes_from_the_caller_or_the_mission_or_is_an_error() -> None:
    relative = parse_mission("name: r\nsteps:\n  - forward: 100\n")
    with pytest.raises(MissionError) as info:
        plan_path(relative)
    assert info.value.issues[0].field == "start"
    here = Pose2D(1.0, 2.0, math.pi / 2)
    plan = plan_path(relative, here)
    assert (
        plan.start == here
        and plan.end.x_m == pytest.approx(1.0)
        and plan.end.y_m == pytest.approx(3.0)
    )
    anchored = parse_mission(
        "name: a\nstart: {x_cm: 0, y_cm: 0, heading_deg: 0}\nsteps:\n  - forward: 100\n"
    )
    assert plan_path(anchored, here).start == here  # the rover's own pose wins


def test_plan_path_checks_the_site_from_the_callers_start() -> None:
    relative = parse_mission("name: r\nsteps:\n  - forward: 200\n")
    plan_path(relative, Pose2D(0.0, 0.0, 0.0), site=LAB)
    with pytest.raises(MissionError, match="leaves the site"):
        plan_path(relative, Pose2D(2.0, 0.0, 0.0), site=LAB)
    with pytest.raises(MissionError, match="the rover's position"):
        plan_path(relative, Pose2D(9.0, 0.0, 0.0), site=LAB)
    with pytest.raises(MissionError, match="already is"):
        plan_path(
            parse_mission("name: g\nsteps:\n  - goto: {x_cm: 100, y_cm: 0}\n"),
            Pose2D(1.0, 0.0, 0.0),
        )


def test_check_mission_on_built_missions() -> None:
    bad = Mission(
        "", None, (Forward(-1.0), Turn(0.0), Wait(0.0), Goto(math.nan, 0.0), Forward(1.0, 0.5))
    )
    fields = [(i.step, i.field) for i in check_mission(bad)]
    assert fields == [
        (None, "name"),
        (1, "forward"),
        (2, "turn"),
        (3, "wait"),
        (4, "x_cm"),
        (5, "speed_cm_s"),
    ]
    assert [i.field for i in check_mission(Mission("e", None, ()))] == ["steps"]


# --- YAML and byte round trips ---------------------------------------------------------
def test_dump_writes_the_simple_form() -> None:
    m = parse_mission(
        "name: sq\nstart: {x_cm: 0, y_cm: 0, heading_deg: 0}\nsteps:\n  - forward: 100\n"
        "  - turn: 90\n  - {forward: 10.5, speed_cm_s: 5}\n  - goto: {x_cm: 1, y_cm: -2}\n"
        "  - wait: 2\n"
    )
    assert dump_mission(m) == (
        "name: sq\nstart: {x_cm: 0, y_cm: 0, heading_deg: 0}\nsteps:\n  - forward: 100\n"
        "  - turn: 90\n  - {forward: 10.5, speed_cm_s: 5}\n  - goto: {x_cm: 1, y_cm: -2}\n"
        "  - wait: 2\n"
    )


SQUARE_BYTES = bytes.fromhex(
    "524d0101097371756172652d316d000000000000000000000000000801000027100200015f90"
    "01000027100200015f9001000027100200015f9001000027100200015f90"
)


def test_square_plan_bytes_are_golden() -> None:
    # The bytes (and so the plan id the link and the TUI show) must not change silently.
    m = load_mission(MISSIONS[[p.stem for p in MISSIONS].index("square-1m")])
    assert encode_plan(m) == SQUARE_BYTES
    assert plan_id(m) == zlib.crc32(SQUARE_BYTES) == 0xC44EFB30
    assert len(SQUARE_BYTES) == 68  # fits one 100-byte XBee 802.15.4 payload


def test_encoding_is_compact_for_long_missions() -> None:
    # The worst case per step: gotos with a speed, alternating between two points.
    steps = tuple(Goto(1.0 if i % 2 else -1.0, 2.0, 0.05) for i in range(MAX_STEPS))
    data = encode_plan(Mission("x" * 64, Pose2D(0, 0, 0), steps, speed_m_s=0.07))
    assert len(data) < 3000  # "a few KB at most": 13 bytes per step


def test_encode_refuses_invalid_missions() -> None:
    with pytest.raises(MissionError, match="does nothing"):
        encode_plan(Mission("x", None, (Forward(0.0),)))


BAD_BYTES = [
    (b"", "truncated"),
    (b"XX" + SQUARE_BYTES[2:], "not a mission plan"),
    (SQUARE_BYTES[:2] + b"\x02" + SQUARE_BYTES[3:], "version 2"),
    (SQUARE_BYTES[:3] + b"\x81" + SQUARE_BYTES[4:], "unknown flags"),
    (SQUARE_BYTES + b"\x00", "1 unexpected bytes"),
    (SQUARE_BYTES[:-1], "truncated"),
    (SQUARE_BYTES[:38] + b"\x09" + SQUARE_BYTES[39:], "unknown step tag 0x09"),
    (SQUARE_BYTES[:38] + b"\x82" + SQUARE_BYTES[39:], "carries a speed"),
    (SQUARE_BYTES[:5] + b"\xff" + SQUARE_BYTES[6:], "not UTF-8"),
    (SQUARE_BYTES[:39] + b"\x00\x00\x00\x00" + SQUARE_BYTES[43:], "forward: 0 cm does nothing"),
]


@pytest.mark.parametrize(("data", "reason"), BAD_BYTES)
def test_decode_rejects_bad_bytes_with_a_reason(data: bytes, reason: str) -> None:
    with pytest.raises(MissionError) as info:
        decode_plan(data)
    assert reason in str(info.value) and "bad plan bytes" in str(info.value)


def test_every_truncation_is_a_mission_error() -> None:
    for n in range(len(SQUARE_BYTES)):
        with pytest.raises(MissionError):
            decode_plan(SQUARE_BYTES[:n])


@given(st.binary(max_size=80))
def test_decode_never_raises_anything_but_mission_error(data: bytes) -> None:
    try:
        decode_plan(b"RM\x01" + data)
    except MissionError:
        pass


# Missions drawn from the valid space, on the quantisation grid of the file units.
def _cm(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.integers(int(lo * 100), int(hi * 100)).map(lambda n: n / 100)


def _m(lo_cm: float, hi_cm: float) -> st.SearchStrategy[float]:
    return _cm(lo_cm, hi_cm).map(lambda cm: cm / 100)


SPEEDS = st.none() | _cm(1, MAX_SPEED_CM_S).map(lambda v: v / 100)
TURN_DEG = st.integers(500, int(MAX_TURN_DEG * 1000)).map(lambda n: n / 1000) | st.integers(
    -int(MAX_TURN_DEG * 1000), -500
).map(lambda n: n / 1000)
STEPS = st.one_of(
    st.builds(Forward, _m(1, MAX_FORWARD_CM), SPEEDS),
    st.builds(Turn, TURN_DEG.map(math.radians)),
    st.builds(Wait, st.integers(1, int(MAX_WAIT_S * 1000)).map(lambda n: n / 1000)),
    st.builds(Goto, _m(-100_000, 100_000), _m(-100_000, 100_000), SPEEDS),
)
TEXT_CHARS = st.characters(codec="utf-8", categories=["L", "N", "P", "S", "Zs"])
NAMES = st.text(TEXT_CHARS, min_size=1, max_size=64).filter(
    lambda s: bool(s.strip()) and s.isprintable()
)
DESCRIPTIONS = st.lists(st.text(TEXT_CHARS, max_size=40).filter(str.isprintable), max_size=3).map(
    "\n".join
)
STARTS = st.none() | st.builds(
    Pose2D,
    _m(-100_000, 100_000),
    _m(-100_000, 100_000),
    st.integers(-179_999, 180_000).map(lambda n: math.radians(n / 1000)),
)


def _no_goto_here(m: Mission) -> bool:
    return not check_mission(m)


MISSIONS_ST = st.builds(
    Mission,
    NAMES,
    STARTS,
    st.lists(STEPS, min_size=1, max_size=20).map(tuple),
    DESCRIPTIONS,
    st.none(),
    SPEEDS,
).filter(_no_goto_here)


@given(MISSIONS_ST)
def test_dump_then_parse_gives_the_same_mission(m: Mission) -> None:
    text = dump_mission(m)
    assert parse_mission(text) == m, text


@given(MISSIONS_ST)
def test_encode_then_decode_gives_the_same_mission(m: Mission) -> None:
    data = encode_plan(m)
    back = decode_plan(data)
    assert back == dataclasses.replace(m, description="")  # the description stays ashore
    assert encode_plan(back) == data  # canonical: same mission, same bytes, same plan id
    assert plan_id(back) == plan_id(m) == zlib.crc32(data)


@given(MISSIONS_ST)
def test_plan_id_ignores_only_the_description(m: Mission) -> None:
    assert plan_id(dataclasses.replace(m, description="other")) == plan_id(m)
    renamed = dataclasses.replace(m, name=("Z" + m.name)[:64])
    if renamed.name != m.name:
        assert plan_id(renamed) != plan_id(m)


TRICKY_TEXT = [
    "yes",
    "null",
    "~",
    "123",
    "1e3",
    "- a",
    "a: b",
    "#x",
    " lead",
    "trail ",
    "'q'",
    '"dq"',
    "ünï ✓",
    "{x}",
    "[1]",
    "&a",
    "*a",
    "!tag",
    "%x",
    "@x",
    "`x",
    "a #b",
    "a\tb",
]


@pytest.mark.parametrize("text", TRICKY_TEXT)
def test_tricky_names_and_descriptions_round_trip(text: str) -> None:
    name = text if text.isprintable() else text.replace("\t", " ")
    for description in ("", text, f"{text}\n  second line\n", "\n\nlast"):
        m = Mission(name, None, (Wait(1.0),), description)
        assert check_mission(m) == []
        assert parse_mission(dump_mission(m)) == m, dump_mission(m)
