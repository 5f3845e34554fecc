"""The only module that opens ports: pyserial ``serial_for_url``, a reader thread, reconnects.

Everything else in ``rover_tui.link`` is sans-I/O; this module is where bytes meet devices.
Choosing the device by URL (pyserial's URL handlers) means the same code runs on a real
serial port (``/dev/ttyUSB0``), a pseudo-terminal, ``socket://127.0.0.1:7001`` for the
simulator, ``loop://`` in tests and ``spy://...`` for a hexdump tap.

Two ways to drive a port:

* ``SerialLink``: ONE background reader thread per link. It calls
  ``on_data(data, t_s)`` with bytes as they arrive and ``on_state(state, detail)`` on state
  changes, both **on the reader thread** (post them to your own loop). ``write()`` is
  thread-safe. An unplugged device (read/write error, EOF, a pty whose master closed, a
  socket server that went away) is reported as ``LOST`` and re-opened with exponential
  backoff until it comes back or ``close()`` is called; the thread never dies on I/O errors.
* ``PolledLink``: no thread, for a single-threaded ``select()`` loop (the rover runner on a
  BeagleBone): ``fileno()`` to wait on, non-blocking ``read_available()``, and
  ``service(now_s)`` to re-open a lost port on the caller's clock.

``write()`` never raises for link trouble: it returns True when the bytes were handed to
the port and False when the link is not open (connecting, lost, closed) or the write failed
(a failed write also starts the reconnect). Callers that must not lose a message keep it
and resend after ``OPEN``.

``loop://`` has no file descriptor, so the reader thread waits in ``read()`` with a short
timeout instead of ``select()`` for such ports (pyserial toolchain notes).
"""

from __future__ import annotations

import io
import os
import re
import select
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum
from typing import Protocol, Self

import serial

from rover_tui.errors import TransportError

DEFAULT_BAUDRATE = 9600  # XBee and many USB-serial defaults (protocols.md §3.1)
DEFAULT_CHUNK = 4096
# A reader waiting on a descriptor is woken by data, close() or a failed write; this
# timeout is only a safety net, so an idle link wakes once a second.
IDLE_WAKEUP_S = 1.0


class Port(Protocol):
    """The part of a pyserial port object this module uses."""

    timeout: float | None
    is_open: bool

    @property
    def in_waiting(self) -> int: ...

    def read(self, size: int = 1) -> bytes: ...

    def write(self, data: bytes) -> int | None: ...

    def fileno(self) -> int: ...

    def close(self) -> None: ...


class LinkState(Enum):
    CONNECTING = "connecting"  # started, first open attempt not finished
    OPEN = "open"
    LOST = "lost"  # open failed or the device went away; retrying with backoff
    CLOSED = "closed"  # close() was called (or a callback raised); no more retries


# What pyserial and the OS raise when a device is gone or a URL is bad. ValueError covers
# select() on a closed descriptor and pyserial's checks of URL parameters.
_IO_ERRORS: tuple[type[Exception], ...] = (serial.SerialException, OSError, ValueError)
# io.UnsupportedOperation is what io.RawIOBase.fileno() raises for ports without one.
_NO_FILENO: tuple[type[Exception], ...] = (AttributeError, io.UnsupportedOperation, *_IO_ERRORS)
# pyserial wraps the OS's error in a message that names the port or the operation again
# ("Could not open port socket://h:p: [Errno 111] Connection refused", "read failed:
# socket disconnected" inside another "read failed: "); io_reason() drops these wrappers.
_WRAPPER = re.compile(r"^(?:read failed|write failed|could not open port .*?): ", re.IGNORECASE)
_ERRNO = re.compile(r"^\[Errno (-?\d+)\] (.*)$", re.DOTALL)
_LOCK = re.compile(r"^could not exclusively lock port .*?: ", re.IGNORECASE)


def io_reason(exc: BaseException) -> str:
    """Why an I/O call failed, said once: the OS's words and errno, without pyserial's
    wrappers that repeat the URL and the operation (the caller names both).

    ``Could not open port socket://h:p: [Errno 111] Connection refused`` becomes
    ``Connection refused (errno 111)``; ``read failed: socket disconnected`` (pyserial's
    own prefix) becomes ``socket disconnected``. Messages that are not such wrappers
    (``Could not configure port: ...``) are kept whole.
    """
    err: BaseException = exc
    for _ in range(4):  # pyserial nests at most twice; the bound guards a cycle
        inner = err.__cause__ or err.__context__
        # str() of SerialException(errno, text) is "[Errno N] text": match the text.
        text = err.strerror if isinstance(err, OSError) and err.strerror else str(err)
        if not (isinstance(inner, OSError) and _WRAPPER.match(text)):
            break
        err = inner
    code = err.errno if isinstance(err, OSError) else None
    text = err.strerror if isinstance(err, OSError) and err.strerror else str(err)
    while (stripped := _WRAPPER.sub("", text, count=1)) != text:
        text = stripped
    if (m := _ERRNO.match(text)) is not None:
        code, text = int(m.group(1)), m.group(2)
    text = _LOCK.sub("could not exclusively lock it: ", text, count=1)
    if isinstance(code, int):
        text = text.replace(f": [Errno {code}] ", ": ")
        return f"{text} (errno {code})"
    return text or type(err).__name__


@dataclass(frozen=True, slots=True)
class Backoff:
    """Reconnect delays: ``initial_s`` doubling (``factor``) up to ``max_s``."""

    initial_s: float = 0.1
    factor: float = 2.0
    max_s: float = 5.0

    def __post_init__(self) -> None:
        if not (self.initial_s > 0 and self.factor >= 1 and self.max_s >= self.initial_s):
            raise TransportError(
                "backoff needs initial_s > 0, factor >= 1 and max_s >= initial_s; got "
                f"initial_s={self.initial_s}, factor={self.factor}, max_s={self.max_s}"
            )

    def delay_s(self, failures: int) -> float:
        """Delay before the next attempt after ``failures`` consecutive failures (>= 1)."""
        exponent = max(0, failures - 1)
        # Cap the exponent so that a link down for days cannot overflow a float.
        return float(min(self.max_s, self.initial_s * self.factor ** min(exponent, 64)))


def open_port(
    url: str,
    baudrate: int = DEFAULT_BAUDRATE,
    *,
    timeout: float | None = 0.0,
    write_timeout: float | None = 1.0,
) -> Port:
    """Open ``url`` (device path, pty path, ``loop://``, ``socket://h:p``, ``spy://...``).

    8 data bits, no parity, 1 stop bit, no flow control. ``timeout=0`` (the default) makes
    ``read()`` non-blocking; ``write_timeout`` bounds a write to a stalled port. A device
    is opened exclusively (``flock``): a second program on the same port (a runner started
    by hand beside the service) fails to open it instead of splitting its bytes. Any
    failure raises TransportError naming the URL.
    """
    try:
        port: Port = serial.serial_for_url(
            url,
            baudrate=baudrate,
            bytesize=serial.EIGHTBITS,
            parity=serial.PARITY_NONE,
            stopbits=serial.STOPBITS_ONE,
            xonxoff=False,
            rtscts=False,
            dsrdtr=False,
            timeout=timeout,
            write_timeout=write_timeout,
            exclusive=True,
        )
    except _IO_ERRORS as exc:
        raise TransportError(f"cannot open {url}: {io_reason(exc)}") from exc
    return port


def port_fileno(port: Port) -> int | None:
    """The port's file descriptor for ``select()``, or None (``loop://`` has none)."""
    try:
        fd = port.fileno()
    except _NO_FILENO:
        return None
    return fd if isinstance(fd, int) and fd >= 0 else None


def read_available(port: Port, max_bytes: int = DEFAULT_CHUNK) -> bytes:
    """What the port has now, without waiting; the port must be open with ``timeout=0``.

    Raises TransportError when the device is gone (a hung-up pty or closed socket reads as
    ready but empty, which pyserial reports as an error), so a select() loop cannot spin.
    """
    try:
        return bytes(port.read(max_bytes))
    except _IO_ERRORS as exc:
        raise TransportError(f"read failed: {io_reason(exc)}") from exc


def _close_quietly(port: Port) -> None:
    # The port is being dropped because it already failed; a second error while closing
    # it says nothing new, and the caller has reported the first one.
    try:
        port.close()
    except _IO_ERRORS:
        pass


StateCallback = Callable[[LinkState, str], None]
DataCallback = Callable[[bytes, float], None]


class Opener(Protocol):
    """How a link opens its port: ``open_port`` by default, or a wrapper around it (a
    recorder that timestamps raw bytes, a fault injector in tests)."""

    def __call__(
        self, url: str, baudrate: int, *, timeout: float | None, write_timeout: float | None
    ) -> Port: ...


class SerialLink:
    """A port read by one background thread, re-opened with backoff when it is lost.

    ``on_data(data, t_s)`` gets each chunk read, stamped with ``clock()`` just after the read.
    Ports with a file descriptor are waited on with ``select()`` together with a wake-up
    pipe, so an idle link costs no CPU and ``close()`` or a failed write interrupts the wait
    at once; ports without one (``loop://``) are polled every ``read_timeout_s``.
    ``on_state(state, detail)`` is called on every state change, and again with ``LOST`` and
    a new detail after each failed re-open attempt (``"...; retry 3 in 0.4 s"``). Both run on
    the reader thread. If ``on_data`` raises, the link stops: state ``CLOSED`` with the
    error as detail, and the exception kept in ``callback_error``.
    """

    def __init__(
        self,
        url: str,
        on_data: DataCallback,
        on_state: StateCallback | None = None,
        *,
        baudrate: int = DEFAULT_BAUDRATE,
        clock: Callable[[], float] = time.monotonic,
        backoff: Backoff | None = None,
        read_timeout_s: float = 0.05,
        write_timeout_s: float | None = 1.0,
        chunk_size: int = DEFAULT_CHUNK,
        opener: Opener = open_port,
    ) -> None:
        if read_timeout_s <= 0:
            raise TransportError(f"read_timeout_s must be > 0; got {read_timeout_s}")
        if chunk_size < 1:
            raise TransportError(f"chunk_size must be >= 1; got {chunk_size}")
        self.url = url
        self.baudrate = baudrate
        self.backoff = backoff or Backoff()
        self.read_timeout_s = read_timeout_s
        self.write_timeout_s = write_timeout_s
        self.chunk_size = chunk_size
        self.bytes_read = 0
        self.bytes_written = 0
        self.opens = 0  # successful opens, so reconnects = opens - 1
        self.callback_error: BaseException | None = None
        self._on_data = on_data
        self._on_state = on_state
        self._clock = clock
        self._opener = opener
        self._state = LinkState.CONNECTING
        self._stop = threading.Event()
        self._lock = threading.Lock()  # guards _port, _state and _write_failure
        self._port: Port | None = None
        self._write_failure: str | None = None
        self._thread: threading.Thread | None = None
        self._wake_r: int | None = None  # self-pipe: a byte here interrupts select()
        self._wake_w: int | None = None

    @property
    def state(self) -> LinkState:
        return self._state

    def start(self) -> None:
        """Start the reader thread (once)."""
        if self._thread is not None or self._stop.is_set():
            raise TransportError(f"link {self.url!r} was already started or closed")
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_w, False)
        self._thread = threading.Thread(
            target=self._run, name=f"SerialLink({self.url})", daemon=True
        )
        self._thread.start()

    def __enter__(self) -> Self:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def write(self, data: bytes) -> bool:
        """Hand ``data`` to the port; False if the link is not open or the write failed."""
        with self._lock:
            port = self._port
            if port is None or self._state is not LinkState.OPEN:
                return False
            try:
                port.write(bytes(data))
            except serial.SerialTimeoutException:
                return False  # stalled, not necessarily gone: the reader will tell
            except _IO_ERRORS as exc:
                self._write_failure = f"write failed: {io_reason(exc)}"
                self._wake()
                return False
            self.bytes_written += len(data)
        return True

    def close(self, timeout_s: float = 2.0) -> None:
        """Stop retrying, close the port and join the reader thread. Idempotent."""
        self._stop.set()
        with self._lock:
            self._wake()
        thread = self._thread
        if thread is None:
            self._set_state(LinkState.CLOSED, "closed")
            return
        if thread is threading.current_thread():
            return  # called from a callback: the thread ends when the callback returns
        thread.join(timeout_s)
        if thread.is_alive():
            raise TransportError(
                f"reader thread for {self.url!r} did not stop within {timeout_s} s"
            )

    # -- reader thread --------------------------------------------------------------------

    def _wake(self) -> None:
        """Interrupt the reader's select(); call with ``_lock`` held (the pipe may close)."""
        if self._wake_w is not None:
            try:
                os.write(self._wake_w, b"\0")
            except BlockingIOError:
                pass  # the pipe is full of wake-ups already: the reader will wake

    def _set_state(self, state: LinkState, detail: str, *, repeat: bool = False) -> None:
        with self._lock:
            if self._state is state and not repeat:
                return
            if self._state is LinkState.CLOSED:
                return
            self._state = state
        if self._on_state is not None:
            self._on_state(state, detail)

    def _run(self) -> None:
        failures = 0
        detail = "closed"
        self._set_state(LinkState.CONNECTING, self.url, repeat=True)
        try:
            while not self._stop.is_set():
                try:
                    port = self._opener(
                        self.url, self.baudrate, timeout=0.0, write_timeout=self.write_timeout_s
                    )
                except TransportError as exc:
                    failures += 1
                    delay = self.backoff.delay_s(failures)
                    self._set_state(
                        LinkState.LOST, f"{exc}; retry {failures} in {delay:.2g} s", repeat=True
                    )
                    self._stop.wait(delay)
                    continue
                failures = 0
                with self._lock:
                    self._port = port
                    self._write_failure = None
                self.opens += 1
                self._set_state(LinkState.OPEN, self.url)
                lost = self._pump(port)
                with self._lock:
                    self._port = None  # writers see the link down from here on
                # Outside the lock: pyserial's socket:// close() sleeps 0.3 s.
                _close_quietly(port)
                if lost is None:
                    break
                if self.callback_error is not None:
                    detail = lost
                    break
                failures += 1
                delay = self.backoff.delay_s(failures)
                self._set_state(LinkState.LOST, f"{lost}; retry in {delay:.2g} s")
                self._stop.wait(delay)
        finally:
            with self._lock:
                for fd in (self._wake_r, self._wake_w):
                    if fd is not None:
                        os.close(fd)
                self._wake_r = self._wake_w = None
            self._set_state(LinkState.CLOSED, detail)

    def _pump(self, port: Port) -> str | None:
        """Read until stopped (None) or the port fails (the reason)."""
        fd = port_fileno(port)
        wake = self._wake_r
        assert wake is not None  # created by start(), closed only when _run ends
        if fd is None:
            # No descriptor to select() on: let read() wait, briefly, so close() is prompt.
            port.timeout = self.read_timeout_s
        while not self._stop.is_set():
            if self._write_failure is not None:
                return self._write_failure
            try:
                if fd is not None:
                    ready, _, _ = select.select([fd, wake], [], [], IDLE_WAKEUP_S)
                    if wake in ready:
                        os.read(wake, 4096)  # drained; the loop re-checks stop and failures
                    if fd not in ready:
                        continue
                    data = bytes(port.read(self.chunk_size))
                    if not data:
                        return "end of stream"
                else:
                    data = bytes(port.read(1))
                    if not data:
                        continue
                    waiting = port.in_waiting
                    if waiting:
                        data += bytes(port.read(min(waiting, self.chunk_size)))
            except _IO_ERRORS as exc:
                return f"read failed: {io_reason(exc)}"
            self.bytes_read += len(data)
            t_s = self._clock()
            try:
                self._on_data(data, t_s)
            except Exception as exc:  # noqa: BLE001 - a foreign callback on our thread
                # Reported, not swallowed: the link stops and says why.
                self.callback_error = exc
                return f"on_data raised {type(exc).__name__}: {exc}"
        return None


class PolledLink:
    """A port for a single-threaded ``select()`` loop: no thread, time from the caller.

    Each loop iteration: ``timeout = link.service(now_s)`` (opens or re-opens the port when
    the backoff allows, returns how long until it wants to be called again, or None when
    open); ``select()`` on ``fileno()`` if it is not None; ``read_available()``.
    ``on_state(state, detail)`` is called from these methods on state changes.
    """

    def __init__(
        self,
        url: str,
        on_state: StateCallback | None = None,
        *,
        baudrate: int = DEFAULT_BAUDRATE,
        backoff: Backoff | None = None,
        write_timeout_s: float | None = 1.0,
        chunk_size: int = DEFAULT_CHUNK,
        opener: Opener = open_port,
    ) -> None:
        self.url = url
        self.baudrate = baudrate
        self.backoff = backoff or Backoff()
        self.write_timeout_s = write_timeout_s
        self.chunk_size = chunk_size
        self.opens = 0
        self._opener = opener
        self._on_state = on_state
        self._state = LinkState.CONNECTING
        self._port: Port | None = None
        self._failures = 0
        self._due_s: float | None = None  # next open attempt; None = at the next service()
        self._wait_s = 0.0  # delay to apply when _due_s is resolved

    @property
    def state(self) -> LinkState:
        return self._state

    def fileno(self) -> int | None:
        """Descriptor to select() on while open; None when closed or the port has none."""
        return port_fileno(self._port) if self._port is not None else None

    def service(self, now_s: float) -> float | None:
        """Open the port if it is down and due; seconds until the next call is useful."""
        if self._state is LinkState.CLOSED:
            return None
        if self._port is not None:
            return None
        if self._due_s is None:
            self._due_s = now_s + self._wait_s
        if now_s < self._due_s:
            return self._due_s - now_s
        try:
            self._port = self._opener(
                self.url, self.baudrate, timeout=0.0, write_timeout=self.write_timeout_s
            )
        except TransportError as exc:
            self._failures += 1
            delay = self.backoff.delay_s(self._failures)
            self._due_s = now_s + delay
            self._set_state(LinkState.LOST, f"{exc}; retry {self._failures} in {delay:.2g} s",
                            repeat=True)
            return delay
        self._failures = 0
        self._due_s = None
        self.opens += 1
        self._set_state(LinkState.OPEN, self.url)
        return None

    def read_available(self) -> bytes:
        """Bytes available now (b"" if none or not open); a failure marks the link LOST."""
        if self._port is None:
            return b""
        try:
            return read_available(self._port, self.chunk_size)
        except TransportError as exc:
            self._lose(str(exc))
            return b""

    def write(self, data: bytes) -> bool:
        """Hand ``data`` to the port; False if not open or the write failed (then LOST)."""
        if self._port is None:
            return False
        try:
            self._port.write(bytes(data))
        except serial.SerialTimeoutException:
            return False
        except _IO_ERRORS as exc:
            self._lose(f"write failed: {io_reason(exc)}")
            return False
        return True

    def close(self) -> None:
        if self._port is not None:
            _close_quietly(self._port)
            self._port = None
        self._set_state(LinkState.CLOSED, "closed")

    def _lose(self, reason: str) -> None:
        assert self._port is not None
        _close_quietly(self._port)
        self._port = None
        self._failures += 1
        self._wait_s = self.backoff.delay_s(self._failures)
        self._due_s = None
        self._set_state(LinkState.LOST, f"{reason}; retry in {self._wait_s:.2g} s")

    def _set_state(self, state: LinkState, detail: str, *, repeat: bool = False) -> None:
        if self._state is LinkState.CLOSED or (self._state is state and not repeat):
            return
        self._state = state
        if self._on_state is not None:
            self._on_state(state, detail)
