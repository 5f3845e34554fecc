"""The rover runner must stay light enough for a BeagleBone: no Textual, no Rich, no plots.

Checked in a fresh interpreter, because this test process has imported everything.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

HEADLESS_MODULES = [
    "rover_tui.link",
    "rover_tui.nav",
]
FORBIDDEN = ("textual", "rich", "plotext", "textual_plotext", "rover_tui.screens", "rover_tui.app")


def _loaded_after_import(module: str) -> set[str]:
    code = (
        "import importlib, sys, pkgutil\n"
        f"m = importlib.import_module({module!r})\n"
        "for info in pkgutil.walk_packages(m.__path__, m.__name__ + '.'):\n"
        "    importlib.import_module(info.name)\n"
        "print('\\n'.join(sorted(sys.modules)))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], check=True, capture_output=True, text=True
    ).stdout
    return set(out.split())


@pytest.mark.parametrize("module", HEADLESS_MODULES)
def test_headless_packages_never_load_the_ui(module: str) -> None:
    loaded = _loaded_after_import(module)
    bad = sorted(m for m in loaded if m.split(".")[0] in FORBIDDEN or m.startswith(FORBIDDEN))
    assert not bad, f"importing {module} loaded UI modules: {bad}"
