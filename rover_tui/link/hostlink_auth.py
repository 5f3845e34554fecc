"""Authentication of host-link frames: the shared key, tags, boot ids and replay checks.

Every frame on the host link, in both directions, carries an 8-byte tag (§6 of
docs/link-protocol.md)::

    tag = HMAC-SHA256(key, "rover_tui/hostlink/1" | direction | boot_id u64 | mac_input)[:8]

``mac_input`` is the frame from its version byte to the end of its payload, so the tag
covers the type, the frame counter (``seq``) and every payload byte. ``direction`` (``H``
host -> rover, ``R`` rover -> host) stops a frame from being reflected back at its sender;
``boot_id`` (random per rover boot, announced in the rover heartbeat) binds both directions
to one rover boot, so nothing recorded before a reboot is accepted after it.

The receiver accepts a frame only if its tag verifies and its counter is greater than the
highest it accepted so far (``ReplayGuard``). The rover's counter restarts each boot (the
boot id changes); the host starts above the high-water mark the rover announces, so a
restarted operator TUI works at once.

This module owns only the cryptography and the key file format; the decisions (what to do
with a frame that fails) belong to the endpoints in ``hostlink_session``.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import secrets
import string
from dataclasses import dataclass
from enum import IntEnum
from pathlib import Path
from typing import Final, Literal

from rover_tui.errors import ConfigError, Issue
from rover_tui.link.hostlink_wire import TAG_BYTES, Signer

__all__ = [
    "KEY_MIN_BYTES",
    "TAG_DOMAIN",
    "Direction",
    "ReplayGuard",
    "ReplayVerdict",
    "TagKey",
    "check_key",
    "key_from_hex",
    "load_key",
    "load_key_file",
    "make_signer",
    "new_boot_id",
    "new_key_hex",
]

KEY_MIN_BYTES: Final = 16  # 128 bits; 32 bytes (openssl rand -hex 32) is recommended
TAG_DOMAIN: Final = b"rover_tui/hostlink/1"  # domain separation if the key is ever reused


class Direction(IntEnum):
    """Who sent a frame; one byte of the MAC input."""

    HOST_TO_ROVER = 0x48  # "H"
    ROVER_TO_HOST = 0x52  # "R"


# --- Keys -------------------------------------------------------------------------------


def check_key(key: bytes, *, source: str = "link key", file: str | None = None) -> bytes:
    """``key`` if it is long enough, else ``ConfigError`` (the message never shows the key)."""
    if not isinstance(key, (bytes, bytearray)):
        raise ConfigError(Issue(f"{source}: expected bytes, got {type(key).__name__}",
                                file=file, field=None if file else "key"))
    if len(key) < KEY_MIN_BYTES:
        raise ConfigError(Issue(
            f"{source}: {len(key)} bytes is too short; at least {KEY_MIN_BYTES} bytes "
            f"({2 * KEY_MIN_BYTES} hex digits) are required (make one with "
            "`openssl rand -hex 32`)",
            file=file, field=None if file else "key",  # a key file is the key
        ))
    return bytes(key)


def key_from_hex(text: str, *, source: str = "link key", file: str | None = None) -> bytes:
    """Parse a hex key; whitespace and ``:`` separators are ignored."""
    digits = "".join(ch for ch in text if not ch.isspace() and ch != ":")
    if digits.lower().startswith("0x"):
        digits = digits[2:]
    bad = sorted({ch for ch in digits if ch not in string.hexdigits})
    if bad:
        raise ConfigError(Issue(
            f"{source}: expected hex digits, found {len(bad)} other character(s)",
            file=file, field=None if file else "key",  # a key file is the key
        ))
    if len(digits) % 2:
        raise ConfigError(Issue(f"{source}: odd number of hex digits ({len(digits)})",
                                file=file, field=None if file else "key"))
    return check_key(bytes.fromhex(digits), source=source, file=file)


DEV_KEY_FILE = Path(__file__).resolve().parents[1] / "data" / "dev-link.key"
"""The public development key (package data, so a plain install finds it too): what the
simulated rover and the TUI use out of the box. Never a real rover's key."""


def load_key_file(path: str | os.PathLike[str]) -> bytes:
    """Read a key file: hex text on one or more lines; lines starting with ``#`` are
    comments. A missing or unreadable file is a ``ConfigError``."""
    p = Path(path)
    try:
        text = p.read_text(encoding="ascii")
    except FileNotFoundError:
        raise ConfigError(Issue("link key file not found", file=str(p))) from None
    except UnicodeDecodeError as exc:
        raise ConfigError(Issue(f"link key file is not hex text (byte {exc.start} is not "
                                "ASCII)", file=str(p))) from None
    except OSError as exc:
        raise ConfigError(Issue(f"cannot read link key file: {exc.strerror or exc}",
                                file=str(p))) from None
    lines = [ln for ln in text.splitlines() if not ln.lstrip().startswith("#")]
    return key_from_hex("\n".join(lines), source="link key file", file=str(p))


def load_key(*, hex_key: str | None = None, key_file: str | os.PathLike[str] | None = None,
             ) -> bytes:
    """The link key from configuration: exactly one of ``hex_key`` or ``key_file``."""
    if (hex_key is None) == (key_file is None):
        raise ConfigError(Issue("link key: give exactly one of a hex key or a key file",
                                field="key"))
    if hex_key is not None:
        return key_from_hex(hex_key)
    assert key_file is not None
    return load_key_file(key_file)


def new_key_hex(n_bytes: int = 32) -> str:
    """A fresh random key as hex, for a new deployment's key file."""
    return secrets.token_hex(max(n_bytes, KEY_MIN_BYTES))


def new_boot_id() -> int:
    """A random 64-bit boot id; the runner draws one per start and never reuses it."""
    return secrets.randbits(64)


# --- Tags -------------------------------------------------------------------------------


class TagKey:
    """A key prepared for tagging: the HMAC state after the domain prefix is computed once
    and copied per frame. ``repr`` does not show the key."""

    __slots__ = ("_base",)

    def __init__(self, key: bytes) -> None:
        self._base = hmac.new(check_key(key), TAG_DOMAIN, hashlib.sha256)

    def __repr__(self) -> str:
        return "TagKey(<hidden>)"

    def tag(self, direction: Direction, boot_id: int, mac_input: bytes) -> bytes:
        h = self._base.copy()
        h.update(bytes([direction]) + boot_id.to_bytes(8, "big") + mac_input)
        return h.digest()[:TAG_BYTES]

    def verify(self, direction: Direction, boot_id: int, mac_input: bytes, tag: bytes) -> bool:
        return hmac.compare_digest(self.tag(direction, boot_id, mac_input), tag)

    def signer(self, direction: Direction, boot_id: int) -> Signer:
        def sign(mac_input: bytes) -> bytes:
            return self.tag(direction, boot_id, mac_input)

        return sign


def make_signer(key: bytes, direction: Direction, boot_id: int) -> Signer:
    """A ``Signer`` for ``hostlink.encode``: tags frames for one direction and rover boot."""
    return TagKey(key).signer(direction, boot_id)


# --- Replay ------------------------------------------------------------------------------

ReplayVerdict = Literal["fresh", "duplicate", "replay"]


@dataclass(slots=True)
class ReplayGuard:
    """The highest counter accepted from one sender (in one rover boot).

    ``check`` says ``fresh`` for a counter above the high-water mark, ``duplicate`` for an
    exact copy of the last accepted frame (radio-level retransmission: drop it silently),
    ``replay`` for anything else at or below the mark. Call ``accept`` only after the tag
    verified, so a forged frame cannot move the mark."""

    hwm: int = 0
    last_tag: bytes = b""

    def check(self, counter: int, tag: bytes) -> ReplayVerdict:
        if counter > self.hwm:
            return "fresh"
        if counter == self.hwm and self.last_tag and hmac.compare_digest(tag, self.last_tag):
            return "duplicate"
        return "replay"

    def accept(self, counter: int, tag: bytes) -> None:
        self.hwm = counter
        self.last_tag = tag
