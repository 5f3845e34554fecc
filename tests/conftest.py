"""Test-wide settings: deterministic, colourful, and bounded in time on a 2-core machine."""

from __future__ import annotations

import os

from hypothesis import HealthCheck, settings

# NO_COLOR makes Textual snapshots monochrome and fail (toolchain.md).
os.environ.pop("NO_COLOR", None)

settings.register_profile(
    "ci",
    max_examples=150,
    deadline=None,  # a shared 2-core machine has noisy timing; deadlines would flake
    suppress_health_check=[HealthCheck.too_slow],
    derandomize=True,  # same examples every run: a red CI run reproduces locally
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
