"""What every stream decoder in ``rover_tui.link`` shares: rejected frames and counters.

A serial line is noisy, so a decoder never raises on what it reads. It hunts for the
protocol's sync bytes, returns each rejected candidate frame as a ``BadFrame`` in stream
order (so a tool can show where the garbage was), counts it by reason, and resumes the
hunt one byte after the rejected sync so that a valid frame hidden behind a false sync is
still found.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Literal

RejectReason = Literal[
    "bad_checksum",  # CRC / checksum mismatch
    "bad_length",  # length field impossible for the protocol or for the message type
    "unknown_type",  # well-formed frame of a type this codec does not know
    "truncated",  # the stream ended (flush) inside a frame, or a payload is too short
    "bad_payload",  # checksum fine but the content is invalid (e.g. bad enum value)
    "auth_failed",  # host link only: missing/invalid authentication tag or replay
]


@dataclass(frozen=True, slots=True)
class BadFrame:
    """A candidate frame the decoder rejected. ``offset`` counts bytes fed since creation."""

    reason: RejectReason
    offset: int
    raw: bytes
    detail: str = ""


@dataclass(slots=True)
class DecoderStats:
    """Running totals of one decoder; ``bytes_skipped`` counts bytes outside any good frame."""

    frames: int = 0
    rejected: Counter[str] = field(default_factory=Counter)
    bytes_skipped: int = 0

    def reject(self, reason: RejectReason) -> None:
        self.rejected[reason] += 1

    def as_dict(self) -> dict[str, object]:
        return {
            "frames": self.frames,
            "rejected": dict(sorted(self.rejected.items())),
            "bytes_skipped": self.bytes_skipped,
        }
