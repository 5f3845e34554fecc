from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rover_tui.errors import ConfigError, Issue
from rover_tui.nav.site import (
    DEFAULT_SITE,
    NODE_ID_MAX,
    Anchor,
    Site,
    UnknownAnchorError,
    load_site,
    parse_site,
)

SITES = Path(__file__).resolve().parents[2] / "sites"

GOOD = """\
name: test
anchors:
  - {id: 1, x_mm: 0, y_mm: 0}
  - {id: 2, x_mm: 4000, y_mm: 0, z_mm: 1500}
  - {id: 3, x_mm: 0, y_mm: 3000, z_mm: 2000.5}
rover: {radio_id: 9, antenna_height_mm: 200}
"""


def issues_of(text: str, filename: str = "site.yaml") -> list[Issue]:
    with pytest.raises(ConfigError) as exc:
        parse_site(text, filename=filename)
    return exc.value.issues


def only_issue(text: str) -> Issue:
    issues = issues_of(text)
    assert len(issues) == 1, issues
    return issues[0]


# ---------------------------------------------------------------- the default site


def test_default_site_is_the_thesis_triangle() -> None:
    s = DEFAULT_SITE
    assert s.anchor_ids == (101, 103, 106)
    assert s.rover_radio_id == 102
    np.testing.assert_allclose(
        s.positions_m(2), [[-2.3, 0.0], [2.3, 0.0], [0.0, 3.984]], atol=1e-12
    )
    np.testing.assert_allclose(s.positions_m(3)[:, 2], [1.0, 1.0, 1.0])
    # Equilateral to the millimetre: 2300 * sqrt(3) = 3983.7 mm.
    xy = s.positions_m(2)
    sides = [np.linalg.norm(xy[i] - xy[(i + 1) % 3]) for i in range(3)]
    assert max(sides) - min(sides) < 1e-3
    assert s.rover_antenna_height_m == 0.25
    np.testing.assert_allclose(s.height_offsets_m(), [0.75, 0.75, 0.75])
    assert s.boundary_m == ((-3.0, -1.0), (3.0, -1.0), (3.0, 5.0), (-3.0, 5.0))


def test_sites_default_yaml_equals_default_site() -> None:
    assert load_site(SITES / "default.yaml") == DEFAULT_SITE


def test_lab_site_loads_with_five_non_coplanar_anchors() -> None:
    lab = load_site(SITES / "lab-5-anchors.yaml")
    assert lab.name == "lab-5-anchors"
    assert len(lab.anchors) == 5
    assert len(set(lab.positions_m(3)[:, 2])) > 1  # heights differ: 3-D possible
    assert lab.contains(0.0, 0.0)
    assert not lab.contains(3.0, 4.0)  # the workbench corner is left out
    assert lab.contains(2.0, 4.0)  # on the cut-out's edge counts as inside


def test_site_methods() -> None:
    s = DEFAULT_SITE
    assert s.anchor(103) == Anchor(103, 2.3, 0.0, 1.0)
    assert s.index_of(106) == 2
    assert s.contains(0.0, 1.0)
    assert s.contains(3.0, 5.0)  # corner, inclusive
    assert not s.contains(3.01, 0.0)
    with pytest.raises(ValueError, match="dims must be 2 or 3"):
        s.positions_m(4)


def test_positions_are_fresh_arrays() -> None:
    p = DEFAULT_SITE.positions_m()
    p[0, 0] = 99.0
    assert DEFAULT_SITE.positions_m()[0, 0] == -2.3


def test_unknown_anchor_is_a_clear_error_not_a_keyerror() -> None:
    with pytest.raises(UnknownAnchorError, match=r"anchor 104 is not on site 'default' "
                       r"\(anchors: 101, 103, 106\)"):
        DEFAULT_SITE.anchor(104)
    with pytest.raises(LookupError):
        DEFAULT_SITE.index_of(7)


# ---------------------------------------------------------------- validation in code


def test_site_built_in_code_is_validated() -> None:
    with pytest.raises(ConfigError) as exc:
        Site("bad", (Anchor(1, 0, 0), Anchor(1, 1, 0)), 1, 0.0, ((0, 0), (1, 0)))
    fields = {i.field for i in exc.value.issues}
    assert {"anchors", "anchors[1].id", "rover.radio_id", "boundary_mm"} <= fields


def test_site_is_frozen() -> None:
    with pytest.raises(AttributeError):
        DEFAULT_SITE.name = "x"  # type: ignore[misc]


# ---------------------------------------------------------------- parsing


def test_parse_good_site_converts_mm_to_m_and_defaults() -> None:
    s = parse_site(GOOD)
    assert s.anchors[0] == Anchor(1, 0.0, 0.0, 0.0)  # z_mm defaults to 0
    assert s.anchors[2].z_m == pytest.approx(2.0005)
    assert s.rover_antenna_height_m == pytest.approx(0.2)
    # Default boundary: bounding box grown by 1 m.
    assert s.boundary_m == ((-1.0, -1.0), (5.0, -1.0), (5.0, 4.0), (-1.0, 4.0))


def test_closing_vertex_is_dropped() -> None:
    s = parse_site(GOOD + "boundary_mm: [[0, 0], [1000, 0], [1000, 1000], [0, 1000], [0, 0]]\n")
    assert len(s.boundary_m) == 4


def test_unknown_keys_name_file_line_and_field() -> None:
    issues = issues_of(GOOD.replace("  - {id: 1, x_mm: 0, y_mm: 0}",
                                    "  - {id: 1, x_mm: 0, y_mm: 0, height: 3}") + "colour: red\n")
    by_field = {i.field: i for i in issues}
    assert by_field["anchors[0].height"].line == 3
    assert by_field["anchors[0].height"].file == "site.yaml"
    assert by_field["colour"].line == 7
    assert "unknown key 'colour'" in str(by_field["colour"])
    assert "site.yaml, line 7, field 'colour'" in str(by_field["colour"])


@pytest.mark.parametrize(
    ("old", "new", "field", "line", "text"),
    [
        ("x_mm: 4000", "x_mm: four", "anchors[1].x_mm", 4, "expected a number (mm)"),
        ("x_mm: 4000", "x_mm: true", "anchors[1].x_mm", 4, "expected a number (mm)"),
        ("{id: 1,", "{id: 1.5,", "anchors[0].id", 3, "expected an integer"),
        ("radio_id: 9", "radio_id: '9'", "rover.radio_id", 6, "expected an integer"),
        ("name: test", "name: [a]", "name", 1, "expected a non-empty string"),
        ("name: test", "name: '  '", "name", 1, "expected a non-empty string"),
        ("antenna_height_mm: 200", "antenna_height_mm: .inf", "rover.antenna_height_mm", 6,
         "expected a finite number (mm); got float inf"),
    ],
)
def test_wrong_types(old: str, new: str, field: str, line: int, text: str) -> None:
    issue = only_issue(GOOD.replace(old, new))
    assert (issue.field, issue.line) == (field, line)
    assert text in issue.message


def test_a_boundary_point_that_is_not_a_number_names_the_point_and_the_unit() -> None:
    issue = only_issue(GOOD + "boundary_mm: [[-1000, -1000], [5000, wide], [0, 4000]]\n")
    assert (issue.field, issue.line) == ("boundary_mm[1]", 7)
    assert issue.message == "expected a number (mm); got str 'wide'"


def test_a_misspelt_key_gets_a_suggestion_as_in_the_other_config_files() -> None:
    issue = only_issue(GOOD.replace("radio_id: 9", "radio_idd: 9, radio_id: 9"))
    assert issue.field == "rover.radio_idd"
    assert "did you mean 'radio_id'?" in issue.message


def test_anchors_must_be_a_list_of_mappings() -> None:
    issue = only_issue(GOOD.split("anchors:")[0] + "anchors: 3\nrover: {radio_id: 9, "
                       "antenna_height_mm: 0}\n")
    assert issue.field == "anchors" and "expected a list" in issue.message
    issue = only_issue(GOOD.replace("  - {id: 1, x_mm: 0, y_mm: 0}", "  - 7"))
    assert issue.field == "anchors[0]" and issue.line == 3


@pytest.mark.parametrize("height", ["-1", "-99999", "5001"])
def test_an_antenna_height_off_the_floor_or_above_a_mast_is_an_error(height: str) -> None:
    (issue,) = issues_of(GOOD.replace("antenna_height_mm: 200", f"antenna_height_mm: {height}"))
    assert (issue.line, issue.field) == (6, "rover.antenna_height_mm")
    assert issue.message == f"expected 0..5000 mm above the floor; got {height}"


def test_missing_keys() -> None:
    text = GOOD.replace(", y_mm: 3000", "").replace("rover: {radio_id: 9, ", "rover: {")
    issues = issues_of(text)
    fields = {i.field for i in issues}
    assert fields == {"anchors[2].y_mm", "rover.radio_id"}
    issue = only_issue(GOOD.replace("name: test\n", ""))
    assert issue.field == "name" and "missing required key" in issue.message


def test_duplicate_anchor_ids() -> None:
    issue = only_issue(GOOD.replace("{id: 3,", "{id: 1,"))
    assert (issue.field, issue.line) == ("anchors[2].id", 5)
    assert "duplicate anchor id 1 (also anchors[0])" in issue.message


def test_duplicate_yaml_key() -> None:
    issue = only_issue(GOOD.replace("{id: 1, x_mm: 0,", "{id: 1, x_mm: 0, x_mm: 5,"))
    assert (issue.field, issue.line) == ("anchors[0].x_mm", 3)
    assert "duplicate key" in issue.message


def test_fewer_than_three_anchors() -> None:
    issue = only_issue(GOOD.replace("  - {id: 3, x_mm: 0, y_mm: 3000, z_mm: 2000.5}\n", ""))
    assert (issue.field, issue.line) == ("anchors", 2)
    assert "at least 3 anchors" in issue.message


def test_collinear_anchors() -> None:
    issue = only_issue(GOOD.replace("x_mm: 0, y_mm: 3000", "x_mm: 8000, y_mm: 40"))
    assert (issue.field, issue.line) == ("anchors", 2)
    assert "collinear" in issue.message and "mirror" in issue.message


@pytest.mark.parametrize("bad_id", [0, NODE_ID_MAX + 1, -5])
def test_ids_out_of_p410_range(bad_id: int) -> None:
    issue = only_issue(GOOD.replace("{id: 2,", f"{{id: {bad_id},"))
    assert (issue.field, issue.line) == ("anchors[1].id", 4)
    assert "outside the P410 range" in issue.message


def test_id_range_limits_are_accepted() -> None:
    s = parse_site(GOOD.replace("{id: 2,", f"{{id: {NODE_ID_MAX},"))
    assert NODE_ID_MAX in s.anchor_ids


def test_rover_id_must_differ_from_anchors() -> None:
    issue = only_issue(GOOD.replace("radio_id: 9", "radio_id: 2"))
    assert (issue.field, issue.line) == ("rover.radio_id", 6)
    assert "also an anchor's id" in issue.message


@pytest.mark.parametrize(
    ("boundary", "text"),
    [
        ("[[0, 0], [1000, 0]]", "at least 3 vertices"),
        ("[[0, 0], [2000, 0], [2000, 2000], [1000, -1000], [0, 2000]]", "edge 1 crosses edge 3"),
        # A symmetric bow tie: its lobes cancel to zero area, but it is the crossing that
        # is wrong with it.
        ("[[0, 0], [1000, 1000], [1000, 0], [0, 1000]]", "edge 1 crosses edge 3"),
        ("[[0, 0], [1000, 0], [2000, 0]]", "zero area"),
        ("[[0, 0], [1000, 0], [2000, 0], [3000, 0]]", "zero area"),  # not "crosses": a line
        ("[[0, 0], [1000, 0], [1000, 0], [0, 1000]]", "repeats"),
        ("[[0, 0], [2000, 0], [1000, 0], [1000, 1000]]", "self-intersecting"),  # a spike
    ],
)
def test_bad_boundaries(boundary: str, text: str) -> None:
    issue = only_issue(GOOD + f"boundary_mm: {boundary}\n")
    assert (issue.field, issue.line) == ("boundary_mm", 7)
    assert text in issue.message


def test_boundary_points_must_be_pairs() -> None:
    issue = only_issue(GOOD + "boundary_mm:\n  - [0, 0]\n  - [1, 2, 3]\n  - [0, 5]\n")
    assert (issue.field, issue.line) == ("boundary_mm[1]", 9)


def test_every_issue_is_reported_at_once() -> None:
    text = GOOD.replace("x_mm: 4000", "x_mm: far").replace("radio_id: 9", "radio_id: x")
    assert len(issues_of(text)) == 2


def test_yaml_syntax_error_has_a_line() -> None:
    issue = only_issue("name: x\nanchors: [\n  {id: 1\n")
    assert issue.file == "site.yaml" and issue.line is not None
    assert "not valid YAML" in issue.message


def test_empty_and_non_mapping_files() -> None:
    assert "empty" in only_issue("").message
    assert "expected a mapping" in only_issue("- 1\n- 2\n").message


def test_load_site_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read site file") as exc:
        load_site(tmp_path / "nope.yaml")
    assert exc.value.issues[0].file == str(tmp_path / "nope.yaml")


def test_load_site_not_utf8_names_the_file_and_byte_offset(tmp_path: Path) -> None:
    path = tmp_path / "s.yaml"
    path.write_bytes(b"name: x\n\xff\n")
    with pytest.raises(ConfigError) as exc:
        load_site(path)
    (issue,) = exc.value.issues
    assert issue.file == str(path) and "cannot read site file" in issue.message
    assert "byte 0xff in position 8" in issue.message


def test_load_site_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(GOOD.replace("radio_id: 9", "radio_id: 0"))
    with pytest.raises(ConfigError) as exc:
        load_site(path)
    assert exc.value.issues[0].file == str(path)
    assert str(path) in str(exc.value)


def test_an_unsupported_yaml_tag_is_an_issue_not_a_traceback() -> None:
    issue = only_issue(GOOD.replace("name: test", "name: !foo test"))
    assert (issue.line, issue.field) == (1, "name")
    assert "unsupported YAML tag '!foo'" in issue.message


def test_numbers_in_exponent_form_are_numbers() -> None:
    site = parse_site(GOOD.replace("x_mm: 4000", "x_mm: 4e3"))
    assert site.anchor(2).x_m == 4.0
