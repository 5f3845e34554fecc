"""Operator settings: where the rover is, which key, site, folders and theme.

``Settings`` is built once in ``__main__`` (from an optional YAML file, then the command
line) and passed to the app; nothing reads it from a global. It has no UI imports, so
the host layer and the tests build it too. Paths in a settings file are relative to that
file's folder; paths on the command line are relative to the working directory.

Example settings file (every key optional)::

    link:
      url: /dev/ttyUSB0        # device path or pyserial URL; absent: a simulated rover
      baud: 115200
      api_mode: 2              # XBee AP: 0 transparent, 1 API, 2 API escaped
      key_file: ../configs/field-link.key
      rover_id: 3              # follow only this rover's heartbeats
    site: ../sites/lab-5-anchors.yaml
    missions_dir: ../missions
    sites_dir: ../sites
    logs_dir: ../logs
    theme: light               # dark | light
    record: true               # write a session log for every session
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from rover_tui.errors import ConfigError, Issue
from rover_tui.link.hostlink_auth import DEV_KEY_FILE

__all__ = ["API_MODES", "DEV_KEY_FILE", "THEMES", "Settings", "load_settings"]

THEMES = {"dark": "textual-dark", "light": "textual-light"}
API_MODES = (0, 1, 2)


@dataclass(frozen=True, slots=True)
class Settings:
    """Everything the operator can choose; see the module docstring for the file format."""

    link_url: str | None = None
    """Device path or pyserial URL of the operator's XBee; None starts a simulated rover
    (``rover-runner --sim``) and connects to it through the same link code."""
    baud: int = 9600
    """Serial rate of the XBee's UART (its BD setting)."""
    api_mode: int = 0
    """The XBee's AP setting: 0 transparent, 1 API, 2 API with escaping."""
    key_file: Path | None = None
    """Hex key file shared with the rover. None with the simulated rover: the runner's
    development key (``sim_key_file``)."""
    rover_id: int | None = None
    """Follow only heartbeats from this rover id (None: any rover with the key)."""
    site_file: Path | None = None
    """The site (anchors, boundary); None: the built-in default site."""
    mission_file: Path | None = None
    """A mission to open on the Mission screen at start."""
    autostart: bool = False
    """Upload and start ``mission_file`` once the rover is connected (demos, smoke tests)."""
    missions_dir: Path = Path("missions")
    """Where Open lists and Save as writes missions."""
    sites_dir: Path = Path("sites")
    """Where the Site screen lists site files."""
    logs_dir: Path = Path("logs")
    """Where session logs are written and the Logs screen looks for them."""
    state_dir: Path = Path(".rover-tui")
    """Where the Mission screen autosaves its draft."""
    theme: str = "dark"
    """``dark`` or ``light`` (toggled at run time with a key)."""
    record: bool = True
    """Record every session (port bytes, timestamped) to ``logs_dir``."""
    sim_key_file: Path = DEV_KEY_FILE
    """The simulated rover's key: the repository's development key; passed to the runner
    (``--key-file``) so both ends use the same file."""
    sim_args: tuple[str, ...] = field(default_factory=tuple)
    """Extra arguments after ``rover-runner --sim`` (e.g. a speed factor in tests)."""

    @property
    def simulated(self) -> bool:
        return self.link_url is None

    @property
    def textual_theme(self) -> str:
        return THEMES[self.theme]

    def replace(self, **changes: Any) -> Settings:
        return dataclasses.replace(self, **changes)

    def effective_key_file(self) -> Path:
        """The key file this session uses (the dev key for the simulated rover)."""
        if self.key_file is not None:
            return self.key_file
        if self.simulated:
            return self.sim_key_file
        raise ConfigError(Issue("a real link needs a key file: set link.key_file in the "
                                "settings file or pass --key-file", field="link.key_file"))


# File key -> (Settings field, kind, allowed values); kind "path" is relative to the file.
_Spec = tuple[str, type | str, tuple[Any, ...]]
_TOP: dict[str, _Spec] = {
    "site": ("site_file", "path", ()), "mission": ("mission_file", "path", ()),
    "missions_dir": ("missions_dir", "path", ()), "sites_dir": ("sites_dir", "path", ()),
    "logs_dir": ("logs_dir", "path", ()), "state_dir": ("state_dir", "path", ()),
    "theme": ("theme", str, tuple(THEMES)), "record": ("record", bool, ()),
    "autostart": ("autostart", bool, ()),
}
_LINK: dict[str, _Spec] = {
    "url": ("link_url", str, ()), "baud": ("baud", int, ()),
    "api_mode": ("api_mode", int, API_MODES), "key_file": ("key_file", "path", ()),
    "rover_id": ("rover_id", int, ()),
}
_BAD = object()  # a value already reported as an issue


def _line(node: yaml.Node) -> int:
    return node.start_mark.line + 1


class _Reader:
    """Checks one settings file's values against the specs, collecting every issue."""

    def __init__(self, file: Path) -> None:
        self.file = file
        self.issues: list[Issue] = []
        self.changes: dict[str, Any] = {}

    def issue(self, message: str, node: yaml.Node, name: str) -> None:
        self.issues.append(Issue(message, file=str(self.file), line=_line(node), field=name))

    def mapping(self, node: yaml.Node, specs: dict[str, _Spec], prefix: str = "") -> None:
        for key_node, value in node.value:
            key = str(key_node.value)
            name = prefix + key
            if key == "link" and not prefix:
                if isinstance(value, yaml.MappingNode):
                    self.mapping(value, _LINK, "link.")
                else:
                    self.issue("expected a mapping", value, "link")
            elif key not in specs:
                known = ", ".join(sorted([*specs, *([] if prefix else ["link"])]))
                self.issue(f"unknown setting (known: {known})", key_node, name)
            else:
                self.value(value, specs[key], name)

    def value(self, node: yaml.Node, spec: _Spec, name: str) -> None:
        field, kind, allowed = spec
        if not isinstance(node, yaml.ScalarNode):
            self.issue(f"expected a single value, got a {type(node).__name__[:-4].lower()}",
                       node, name)
            return
        v = yaml.safe_load(yaml.serialize(node))
        if kind == "path":
            if not isinstance(v, str) or not v:
                self.issue("expected a path", node, name)
            else:
                self.changes[field] = self.file.parent / v
            return
        assert isinstance(kind, type)
        if isinstance(v, bool) is not (kind is bool) or not isinstance(v, kind):
            self.issue(f"expected {kind.__name__}, got {v!r}", node, name)
        elif allowed and v not in allowed:
            self.issue(f"{v!r} is not one of {', '.join(str(a) for a in allowed)}", node, name)
        else:
            self.changes[field] = v


def load_settings(path: str | Path, base: Settings | None = None) -> Settings:
    """Read a settings file over ``base`` (defaults); every problem is reported at once as a
    ``ConfigError`` with file, line and field."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(Issue(f"cannot read settings file: {exc.strerror or exc}",
                                file=str(p))) from exc
    try:
        root = yaml.compose(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        raise ConfigError(Issue(f"not valid YAML: {getattr(exc, 'problem', exc)}", file=str(p),
                                line=mark.line + 1 if mark else None)) from exc
    s = base or Settings()
    if root is None:
        return s
    if not isinstance(root, yaml.MappingNode):
        raise ConfigError(Issue("expected a mapping of settings", file=str(p), line=1))
    reader = _Reader(p)
    reader.mapping(root, _TOP)
    if reader.issues:
        raise ConfigError(reader.issues)
    return s.replace(**reader.changes)
