"""Mission upload status: the value the app feeds in, and the bar that shows it.

The Mission screen never touches the link. The app performs the upload and reports its
progress with :class:`UploadStatus` values (``MissionScreen.show_upload_status``); the
:class:`UploadStatusBar` shows the state prominently, in colour *and* with a glyph and a
word, so it also reads in a monochrome terminal.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from rich.text import Text
from textual.reactive import reactive
from textual.widgets import Static

from rover_tui.errors import RoverError
from rover_tui.host.view import UploadPhase, UploadView

__all__ = ["UploadState", "UploadStatus", "UploadStatusBar", "UploadStatusError"]


class UploadStatusError(RoverError, ValueError):
    """An :class:`UploadStatus` built with values that contradict its state."""


class UploadState(Enum):
    IDLE = "idle"
    UPLOADING = "uploading"
    ACCEPTED = "accepted"
    REFUSED = "refused"
    FAILED = "failed"


@dataclass(frozen=True, slots=True)
class UploadStatus:
    """Where the last upload is. Build with the class methods, e.g. ``uploading(3, 8)``."""

    state: UploadState = UploadState.IDLE
    chunks_acked: int = 0
    """Chunks the rover has acknowledged (uploading)."""
    chunk_count: int = 0
    """Chunks in the transfer (uploading)."""
    plan_id: int | None = None
    """CRC-32 plan id (``nav.mission.plan_id``); required when accepted."""
    reason: str = ""
    """Why the rover refused it or the upload failed; required for those states."""

    def __post_init__(self) -> None:
        if self.state is UploadState.UPLOADING and not (
            self.chunk_count > 0 and 0 <= self.chunks_acked <= self.chunk_count
        ):
            raise UploadStatusError(
                f"uploading needs 0 <= chunks_acked <= chunk_count and chunk_count > 0; "
                f"got {self.chunks_acked}/{self.chunk_count}"
            )
        if self.state is UploadState.ACCEPTED and self.plan_id is None:
            raise UploadStatusError("accepted needs the plan id the rover accepted")
        if self.state in (UploadState.REFUSED, UploadState.FAILED) and not self.reason.strip():
            raise UploadStatusError(f"{self.state.value} needs a reason")

    @classmethod
    def idle(cls) -> UploadStatus:
        return cls()

    @classmethod
    def uploading(
        cls, chunks_acked: int, chunk_count: int, plan_id: int | None = None
    ) -> UploadStatus:
        return cls(UploadState.UPLOADING, chunks_acked, chunk_count, plan_id)

    @classmethod
    def accepted(cls, plan_id: int) -> UploadStatus:
        return cls(UploadState.ACCEPTED, plan_id=plan_id)

    @classmethod
    def refused(cls, reason: str, plan_id: int | None = None) -> UploadStatus:
        return cls(UploadState.REFUSED, plan_id=plan_id, reason=reason)

    @classmethod
    def failed(cls, reason: str, plan_id: int | None = None) -> UploadStatus:
        return cls(UploadState.FAILED, plan_id=plan_id, reason=reason)

    @classmethod
    def of_upload(cls, u: UploadView) -> UploadStatus:
        """The bar's value for the session's upload (``RoverView.upload``)."""
        if u.phase is UploadPhase.UPLOADING:
            return cls.uploading(min(u.chunks_acked, u.chunk_count), max(u.chunk_count, 1),
                                 u.plan_id)
        if u.phase is UploadPhase.ACCEPTED and u.plan_id is not None:
            return cls.accepted(u.plan_id)
        if u.phase is UploadPhase.REFUSED:
            return cls.refused(u.reason or "refused", u.plan_id)
        if u.phase is UploadPhase.FAILED:
            return cls.failed(u.reason or "failed", u.plan_id)
        return cls.idle()

    @property
    def busy(self) -> bool:
        """True while a transfer is in progress (a second upload is refused)."""
        return self.state is UploadState.UPLOADING


_BAR_CELLS = 10


def status_text(status: UploadStatus, *, outdated: bool = False) -> Text:
    """One line for the bar: glyph, state word, details. ``outdated``: the editor's mission
    is no longer the one the rover accepted."""
    plan_hex = f"0x{status.plan_id:08X}" if status.plan_id is not None else ""
    if status.state is UploadState.IDLE:
        text = Text("○ NOT UPLOADED  ")
        text.append("upload with the Upload key when the mission is valid", style="italic")
        return text
    if status.state is UploadState.UPLOADING:
        k, n = status.chunks_acked, status.chunk_count
        filled = round(_BAR_CELLS * k / n)
        bar = "█" * filled + "░" * (_BAR_CELLS - filled)
        plan = f" · plan {plan_hex}" if plan_hex else ""
        return Text(f"⇪ UPLOADING  {bar} {k}/{n} chunks{plan}")
    if status.state is UploadState.ACCEPTED:
        text = Text(f"✔ ACCEPTED by the rover: plan {plan_hex}")
        if outdated:
            text.append("  (the editor has changed since: upload again)", style="bold")
        return text
    plan = f" (plan {plan_hex})" if plan_hex else ""
    if status.state is UploadState.REFUSED:
        return Text(f"✖ REFUSED by the rover{plan}: {status.reason}")
    return Text(f"⚠ UPLOAD FAILED{plan}: {status.reason}")


class UploadStatusBar(Static):
    """A one-line bar coloured by state (classes ``-idle``, ``-uploading``, ...)."""

    DEFAULT_CSS = """
    UploadStatusBar {
        height: 1;
        width: 1fr;
        padding: 0 1;
        text-wrap: nowrap;
        text-overflow: ellipsis;
        background: $panel;
        color: $text-muted;
        &.-uploading { background: $primary; color: $text; text-style: bold; }
        &.-accepted { background: $success; color: $text; text-style: bold; }
        &.-refused { background: $error; color: $text; text-style: bold; }
        &.-failed { background: $warning; color: $text; text-style: bold; }
        &.-outdated { background: $success-darken-3; }
    }
    """

    status: reactive[UploadStatus] = reactive(UploadStatus, init=False)
    outdated: reactive[bool] = reactive(False, init=False)

    def on_mount(self) -> None:
        self._show()

    def watch_status(self) -> None:
        self._show()

    def watch_outdated(self) -> None:
        self._show()

    def _show(self) -> None:
        for state in UploadState:
            self.set_class(self.status.state is state, f"-{state.value}")
        self.set_class(
            self.outdated and self.status.state is UploadState.ACCEPTED, "-outdated"
        )
        self.update(status_text(self.status, outdated=self.outdated))
