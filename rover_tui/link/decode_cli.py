"""``rover-decode``: decode a captured byte stream into JSON lines, one per message.

    rover-decode --protocol {rcm,xbus,xbee,link} [--escaped | --api-mode {1,2}] FILE|-

This is the field tool for "what was on that wire?": it runs the same stream decoders as the
runner and the simulator over a capture (a ``spy://`` log converted to binary, a pyserial
capture, a recording of the simulator) and prints what they made of it.

Output, decided for people who pipe it into ``jq`` or grep it:

* stdout: one JSON object per decoded message, in stream order. ``"type"`` is the message
  class name, then the dataclass fields by name (nested dataclasses and NamedTuples become
  objects with their own ``"type"``). bytes are lower-case hex strings; ``IntEnum``/``Enum``
  values are their member name (XBee codes the library does not name read
  ``"UNKNOWN_0xNN"``); ``IntFlag`` values are the list of set flag names, with any unnamed
  remainder as one ``"0xNN"`` string; tuples are lists; NaN and infinities are ``null``
  (JSON has no literal for them).
* Rejected candidates (``BadFrame``) are printed on stdout too, in stream order, as
  ``{"type": "BadFrame", "reason", "offset", "raw", "detail"}``, because where the garbage
  sits between good frames is what one needs to see when debugging a link.
  ``--bad-frames stderr`` moves them to stderr, ``--bad-frames none`` hides them.
* stderr, last line: ``{"frames": N, "rejected": {reason: count}, "bytes_skipped": B}``
  (``DecoderStats.as_dict()``).

Exit status: 0 when the input was read to the end, even if frames were rejected (that is
data, not failure); 1 with a one-line message when the input cannot be read or the
protocol's decoder cannot be imported; 2 for a bad command line. Input is read in chunks
(``--chunk-size``), so large files and pipes work; ``flush()`` is called at the end.

Decoders are imported lazily by protocol, so ``--protocol xbee`` works even if another
codec module is missing or broken.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import json
import math
import os
import sys
from collections.abc import Mapping, Sequence
from enum import Enum, IntFlag
from typing import IO, NoReturn, Protocol

from rover_tui.link.framing import BadFrame, DecoderStats

PROG = "rover-decode"
DEFAULT_CHUNK = 64 * 1024

# protocol -> (module, decoder class); imported only when chosen.
PROTOCOLS: dict[str, tuple[str, str]] = {
    "rcm": ("rover_tui.link.rcm", "RcmDecoder"),
    "xbus": ("rover_tui.link.xbus", "XbusDecoder"),
    "xbee": ("rover_tui.link.xbee", "XbeeDecoder"),
    "link": ("rover_tui.link.hostlink", "LinkDecoder"),
}


class StreamDecoder(Protocol):
    """The stream decoder contract of docs/architecture.md, as far as this tool needs it."""

    stats: DecoderStats

    def feed(self, data: bytes) -> Sequence[object]: ...

    def flush(self) -> Sequence[object]: ...


class CliError(Exception):
    """A one-line reason to stop; ``main`` prints it and exits with ``status``."""

    def __init__(self, message: str, status: int = 1) -> None:
        super().__init__(message)
        self.status = status


# -- JSON --------------------------------------------------------------------------------


def _flag_names(value: IntFlag) -> list[str]:
    names: list[str] = []
    covered = 0
    for member in type(value):
        bits = int(member)
        if bits and member.name and int(value) & bits == bits and not covered & bits:
            names.append(member.name)
            covered |= bits
    rest = int(value) & ~covered
    if rest:
        names.append(f"0x{rest:X}")
    return names


def to_json(value: object) -> object:
    """A JSON-ready form of a decoded value (see the module docstring for the rules)."""
    if value is None or isinstance(value, bool | str):
        return value
    if isinstance(value, IntFlag):  # before int and Enum: IntFlag is both
        return _flag_names(value)
    if isinstance(value, Enum):
        return value.name
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, bytes | bytearray | memoryview):
        return bytes(value).hex()
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        out: dict[str, object] = {"type": type(value).__name__}
        for f in dataclasses.fields(value):
            out[f.name] = to_json(getattr(value, f.name))
        return out
    if isinstance(value, tuple) and hasattr(value, "_fields"):  # NamedTuple
        named: dict[str, object] = {"type": type(value).__name__}
        for name in value._fields:
            named[name] = to_json(getattr(value, name))
        return named
    if isinstance(value, list | tuple):
        return [to_json(v) for v in value]
    if isinstance(value, Mapping):
        return {str(k): to_json(v) for k, v in value.items()}
    tolist = getattr(value, "tolist", None)  # numpy arrays and scalars
    if callable(tolist):
        return to_json(tolist())
    return repr(value)


def _dumps(value: object) -> str:
    return json.dumps(to_json(value), allow_nan=False)


# -- command line ------------------------------------------------------------------------


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        # One line, no usage dump: scripts log it, people read it.
        raise CliError(f"{message} (see {PROG} --help)", status=2)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog=PROG,
        description="Decode a captured byte stream into JSON lines, one per message; "
        "a summary of decoder statistics is the last line on stderr.",
    )
    parser.add_argument("--protocol", "-p", required=True, choices=sorted(PROTOCOLS),
                        help="which decoder to run")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--escaped", action="store_true",
                      help="XBee API mode 2 (escaped); same as --api-mode 2")
    mode.add_argument("--api-mode", type=int, choices=(1, 2), default=None,
                      help="XBee API mode (default 1)")
    parser.add_argument("--bad-frames", choices=("stdout", "stderr", "none"),
                        default="stdout", help="where rejected frames go (default stdout)")
    parser.add_argument("--chunk-size", type=int, default=DEFAULT_CHUNK,
                        help=f"bytes per read (default {DEFAULT_CHUNK})")
    parser.add_argument("input", metavar="FILE", help="capture file, or - for stdin")
    return parser


def make_decoder(protocol: str, escaped: bool = False) -> StreamDecoder:
    """Import the protocol's decoder module now, not before, and build a decoder."""
    module_name, class_name = PROTOCOLS[protocol]
    try:
        module = importlib.import_module(module_name)
        cls = getattr(module, class_name)
    except (ImportError, AttributeError) as exc:
        raise CliError(f"protocol {protocol!r} is not available: {exc}") from exc
    decoder: StreamDecoder = cls(escaped=escaped) if protocol == "xbee" else cls()
    return decoder


def _emit(items: Sequence[object], out: IO[str], bad_out: IO[str] | None) -> None:
    for item in items:
        if isinstance(item, BadFrame):
            if bad_out is not None:
                bad_out.write(_dumps(item) + "\n")
        else:
            out.write(_dumps(item) + "\n")


def decode_stream(
    decoder: StreamDecoder,
    source: IO[bytes],
    out: IO[str],
    bad_out: IO[str] | None,
    chunk_size: int = DEFAULT_CHUNK,
) -> DecoderStats:
    """Feed ``source`` to ``decoder`` in chunks, writing JSON lines; flush at EOF."""
    while True:
        try:
            chunk = source.read(chunk_size)
        except OSError as exc:
            raise CliError(f"read failed: {exc}") from exc
        if not chunk:
            break
        _emit(decoder.feed(chunk), out, bad_out)
    _emit(decoder.flush(), out, bad_out)
    return decoder.stats


def _run(argv: Sequence[str] | None, stdin: IO[bytes], stdout: IO[str], stderr: IO[str]) -> int:
    args = build_parser().parse_args(argv)
    escaped = bool(args.escaped) or args.api_mode == 2
    if (args.escaped or args.api_mode is not None) and args.protocol != "xbee":
        raise CliError("--escaped/--api-mode apply to --protocol xbee only", status=2)
    if args.chunk_size < 1:
        raise CliError(f"--chunk-size must be >= 1; got {args.chunk_size}", status=2)
    decoder = make_decoder(args.protocol, escaped)
    bad_out = {"stdout": stdout, "stderr": stderr, "none": None}[args.bad_frames]
    if args.input == "-":
        stats = decode_stream(decoder, stdin, stdout, bad_out, args.chunk_size)
    else:
        try:
            source = open(args.input, "rb")  # noqa: SIM115 - closed below
        except OSError as exc:
            raise CliError(f"cannot read {args.input!r}: {exc.strerror or exc}") from exc
        with source:
            stats = decode_stream(decoder, source, stdout, bad_out, args.chunk_size)
    stdout.flush()
    stderr.write(json.dumps(stats.as_dict()) + "\n")
    return 0


def main(
    argv: Sequence[str] | None = None,
    *,
    stdin: IO[bytes] | None = None,
    stdout: IO[str] | None = None,
    stderr: IO[str] | None = None,
) -> int:
    """Entry point of ``rover-decode``; returns the exit status."""
    out = stdout if stdout is not None else sys.stdout
    err = stderr if stderr is not None else sys.stderr
    try:
        return _run(argv, stdin if stdin is not None else sys.stdin.buffer, out, err)
    except CliError as exc:
        err.write(f"{PROG}: {exc}\n")
        return exc.status
    except BrokenPipeError:
        # Output piped into `head` and closed: stop quietly, and keep Python from
        # complaining again when it flushes stdout at exit.
        devnull = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(devnull, sys.stdout.fileno())
        except (OSError, ValueError):
            pass
        return 1
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
