"""The runner stays light for a BeagleBone: no UI ever, no simulator on the hardware path.

Checked in fresh interpreters, because this test process has imported everything.
"""

from __future__ import annotations

import subprocess
import sys

UI = ("textual", "rich", "plotext", "textual_plotext", "rover_tui.screens", "rover_tui.widgets",
      "rover_tui.app")


def loaded(code: str) -> set[str]:
    out = subprocess.run([sys.executable, "-c", code + "\nimport sys\n"
                          "print('\\n'.join(sorted(sys.modules)))"],
                         check=True, capture_output=True, text=True).stdout
    return set(out.split())


def _bad(mods: set[str], prefixes: tuple[str, ...]) -> list[str]:
    return sorted(m for m in mods if m.startswith(prefixes))


def test_the_runner_cli_never_loads_the_ui() -> None:
    mods = loaded("import rover_tui.rover.cli as cli\ncli.parser()")
    assert "rover_tui.rover.cli" in mods
    assert not _bad(mods, UI)


def test_every_runner_module_never_loads_the_ui() -> None:
    code = ("import importlib, pkgutil, rover_tui.rover as r\n"
            "for i in pkgutil.walk_packages(r.__path__, 'rover_tui.rover.'):\n"
            "    importlib.import_module(i.name)")
    assert not _bad(loaded(code), UI)


def test_the_hardware_path_does_not_load_the_simulator() -> None:
    code = ("import rover_tui.rover.cli, rover_tui.rover.core, rover_tui.rover.realtime\n"
            "import rover_tui.rover.motors, rover_tui.rover.config, rover_tui.rover.replay")
    mods = loaded(code)
    assert not _bad(mods, ("rover_tui.sim",) + UI)
