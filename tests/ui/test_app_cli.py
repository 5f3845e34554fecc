"""``rover-tui`` arguments and the operator settings file: what they build, and the one
clear line each mistake gets."""

from __future__ import annotations

from pathlib import Path

import pytest

from rover_tui.__main__ import DEFAULT_MISSION, CliError, build, main
from rover_tui.config import DEV_KEY_FILE, Settings, load_settings
from rover_tui.errors import ConfigError
from rover_tui.link.hostlink_auth import load_key_file
from rover_tui.nav.site import DEFAULT_SITE

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture
def in_repo(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(REPO)


def test_no_arguments_means_a_simulated_rover_and_the_square_mission(in_repo: None) -> None:
    s, key, site = build([])
    assert s.simulated and s.link_url is None
    assert s.mission_file == DEFAULT_MISSION and not s.autostart and s.record
    assert key == load_key_file(DEV_KEY_FILE) and site is DEFAULT_SITE
    assert s.effective_key_file() == DEV_KEY_FILE


def test_a_real_link_with_every_option(tmp_path: Path, in_repo: None) -> None:
    keyf = tmp_path / "field.key"
    keyf.write_text("# field key\n" + "ab" * 32 + "\n")
    s, key, site = build(["--link", "/dev/ttyUSB0", "--baud", "115200", "--api-mode", "2",
                          "--key-file", str(keyf), "--mission", "missions/l-shape.yaml",
                          "--autostart", "--site", "sites/lab-5-anchors.yaml",
                          "--logs", str(tmp_path / "logs"), "--no-record", "--theme", "light",
                          "--sim-arg=--seed", "--sim-arg=7", "--sim-speed", "4"])
    assert (s.link_url, s.baud, s.api_mode, s.key_file) == ("/dev/ttyUSB0", 115200, 2, keyf)
    assert key == bytes.fromhex("ab" * 32)
    assert s.autostart and not s.record and s.theme == "light"
    assert s.textual_theme == "textual-light"
    assert s.sim_args == ("--seed", "7", "--speed", "4")
    assert len(site.anchors) == 5


def test_a_settings_file_then_the_command_line(tmp_path: Path, in_repo: None) -> None:
    keyf = tmp_path / "k.key"
    keyf.write_text("cd" * 16)
    cfg = tmp_path / "operator.yaml"
    cfg.write_text(f"link: {{url: 'socket://10.0.0.5:9750', baud: 57600, api_mode: 1, "
                   f"key_file: k.key, rover_id: 3}}\nlogs_dir: logs\ntheme: light\n"
                   f"site: {REPO / 'sites' / 'default.yaml'}\n")
    s, key, _ = build(["--config", str(cfg), "--theme", "dark"])
    assert s.link_url == "socket://10.0.0.5:9750" and s.rover_id == 3 and s.api_mode == 1
    assert s.logs_dir == tmp_path / "logs" and s.key_file == tmp_path / "k.key"
    assert s.theme == "dark" and key == bytes.fromhex("cd" * 16)


@pytest.mark.parametrize(("argv", "match"), [
    (["--link", "/dev/x"], "a real link needs a key file"),
    (["--key-file", "/nonexistent.key"], "link key file not found"),
    (["--mission", "missions/nope.yaml"], "mission file not found: missions/nope.yaml"),
    (["--site", "/nonexistent-site.yaml"], "cannot read site file"),
    (["--baud", "0"], "--baud must be positive"),
    (["--sim-speed", "0"], "--sim-speed must be > 0"),
    (["--api-mode", "2"], "--api-mode needs --link"),
    (["--link", " "], "--link needs a device path or URL"),
    (["--config", "/nonexistent.yaml"], "cannot read settings file"),
])
def test_bad_arguments_give_one_clear_line(argv: list[str], match: str, in_repo: None) -> None:
    with pytest.raises(CliError, match=match):
        build(argv)


def test_autostart_needs_a_valid_mission(tmp_path: Path, in_repo: None) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nsteps:\n  - forward: -5\n  - turn: 9000\n")
    with pytest.raises(CliError, match=r"bad.yaml.*\(and 1 more\)"):
        build(["--mission", str(bad), "--autostart"])
    s, _, _ = build(["--mission", str(bad)])  # without autostart: opened, issues shown
    assert s.mission_file == bad


def test_main_prints_the_error_and_exits_2(capsys: pytest.CaptureFixture[str],
                                           in_repo: None) -> None:
    assert main(["--link", "/dev/x"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rover-tui: error: ") and err.count("\n") == 1
    with pytest.raises(SystemExit) as exc:
        main(["--api-mode", "7"])
    assert exc.value.code == 2


def test_settings_file_reports_every_problem_with_its_line(tmp_path: Path) -> None:
    p = tmp_path / "s.yaml"
    p.write_text("link: {url: /dev/x, api_mode: 3, bogus: 1}\ntheme: pink\nrecord: maybe\n"
                 "logs_dir: [1]\nfoo: 2\nlink2: {}\n")
    with pytest.raises(ConfigError) as exc:
        load_settings(p)
    got = [(i.line, i.field) for i in exc.value.issues]
    assert got == [(1, "link.api_mode"), (1, "link.bogus"), (2, "theme"), (3, "record"),
                   (4, "logs_dir"), (5, "foo"), (6, "link2")]
    p.write_text("link: 3\n")
    with pytest.raises(ConfigError, match="expected a mapping"):
        load_settings(p)
    p.write_text("- a\n")
    with pytest.raises(ConfigError, match="expected a mapping of settings"):
        load_settings(p)
    p.write_text("a: [\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_settings(p)
    p.write_text("")
    assert load_settings(p) == Settings()
