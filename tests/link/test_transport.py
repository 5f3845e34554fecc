"""Transport: open_port, SerialLink (reader thread, reconnects) and PolledLink.

Real ports only: ``loop://``, ``socket://`` against a TCP server thread in the test, and
pseudo-terminal pairs. No sleeps: every wait is a bounded wait on a condition or select().
"""

from __future__ import annotations

import itertools
import os
import select
import socket
import threading
import time
import tty
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from serial import SerialException

from rover_tui.errors import TransportError
from rover_tui.link.transport import (
    Backoff,
    LinkState,
    PolledLink,
    Port,
    SerialLink,
    io_reason,
    open_port,
    port_fileno,
    read_available,
)

WAIT_S = 5.0  # upper bound for anything that should happen "at once" on a loaded machine
FAST = Backoff(initial_s=0.01, factor=2.0, max_s=0.05)


class Recorder:
    """Collects callbacks from the reader thread; tests wait on its condition."""

    def __init__(self) -> None:
        self.cond = threading.Condition()
        self.data = bytearray()
        self.stamps: list[float] = []
        self.states: list[tuple[LinkState, str]] = []
        self.state_times: list[float] = []

    def on_data(self, data: bytes, t_s: float) -> None:
        with self.cond:
            self.data += data
            self.stamps.append(t_s)
            self.cond.notify_all()

    def on_state(self, state: LinkState, detail: str) -> None:
        with self.cond:
            self.states.append((state, detail))
            self.state_times.append(time.monotonic())
            self.cond.notify_all()

    def wait(self, predicate: Callable[[], bool], what: str, timeout_s: float = WAIT_S) -> None:
        with self.cond:
            assert self.cond.wait_for(predicate, timeout_s), f"timed out waiting for {what}"

    def wait_data(self, n: int) -> bytes:
        self.wait(lambda: len(self.data) >= n, f"{n} bytes (have {len(self.data)})")
        return bytes(self.data)

    def count(self, state: LinkState) -> int:
        return sum(1 for s, _ in self.states if s is state)

    def wait_state(self, state: LinkState, times: int = 1) -> None:
        self.wait(lambda: self.count(state) >= times, f"{state} x{times}: {self.states}")


class TcpServer:
    """A local TCP server that echoes, can drop its clients, and can go away entirely."""

    def __init__(self, port: int = 0) -> None:
        self.sock = socket.create_server(("127.0.0.1", port))  # SO_REUSEADDR on POSIX
        self.port: int = self.sock.getsockname()[1]
        self.url = f"socket://127.0.0.1:{self.port}"
        self.cond = threading.Condition()
        self.conns: list[socket.socket] = []
        self.accepted = 0
        self.received = bytearray()
        self.echo = True
        self._thread = threading.Thread(target=self._accept_loop, daemon=True)
        self._thread.start()

    def _accept_loop(self) -> None:
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            with self.cond:
                self.conns.append(conn)
                self.accepted += 1
                self.cond.notify_all()
            threading.Thread(target=self._serve, args=(conn,), daemon=True).start()

    def _serve(self, conn: socket.socket) -> None:
        while True:
            try:
                data = conn.recv(4096)
            except OSError:
                return
            if not data:
                return
            with self.cond:
                self.received += data
                self.cond.notify_all()
            if self.echo:
                try:
                    conn.sendall(data)
                except OSError:
                    return

    def send(self, data: bytes) -> None:
        with self.cond:
            self.cond.wait_for(lambda: self.conns, WAIT_S)
            conn = self.conns[-1]
        conn.sendall(data)

    def wait_accepted(self, n: int) -> None:
        with self.cond:
            assert self.cond.wait_for(lambda: self.accepted >= n, WAIT_S), "no client"

    def drop_clients(self) -> None:
        with self.cond:
            conns, self.conns = self.conns, []
        for conn in conns:
            try:
                conn.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            conn.close()

    def stop(self) -> None:
        # shutdown() wakes the accept() blocked in the server thread on Linux; close() alone
        # would not.
        try:
            self.sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        self.sock.close()
        self._thread.join(WAIT_S)
        self.drop_clients()


class PtyPeer:
    """The far end of a pseudo-terminal: the test holds the master, links open the slave."""

    def __init__(self) -> None:
        self.master, self.slave = os.openpty()
        tty.setraw(self.master)
        self.path = os.ttyname(self.slave)
        self.closed = False

    def send(self, data: bytes) -> None:
        os.write(self.master, data)

    def recv(self, n: int) -> bytes:
        got = b""
        deadline = time.monotonic() + WAIT_S
        while len(got) < n:
            left_s = max(0.0, deadline - time.monotonic())
            ready, _, _ = select.select([self.master], [], [], left_s)
            assert ready, f"pty peer got {got!r}, wanted {n} bytes"
            got += os.read(self.master, n - len(got))
        return got

    def unplug(self) -> None:
        if not self.closed:
            os.close(self.master)
            os.close(self.slave)
            self.closed = True


@pytest.fixture
def server() -> Iterator[TcpServer]:
    srv = TcpServer()
    yield srv
    srv.stop()


@pytest.fixture
def ptys() -> Iterator[list[PtyPeer]]:
    peers: list[PtyPeer] = []
    yield peers
    for peer in peers:
        peer.unplug()


def new_pty(ptys: list[PtyPeer], link_path: Path) -> PtyPeer:
    """A fresh pty pair, with ``link_path`` (a stable name, like /dev/serial/by-id) on it."""
    peer = PtyPeer()
    ptys.append(peer)
    tmp = link_path.with_suffix(".new")
    tmp.unlink(missing_ok=True)
    tmp.symlink_to(peer.path)
    tmp.replace(link_path)
    return peer


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
    return port


@pytest.fixture
def links() -> Iterator[list[SerialLink]]:
    made: list[SerialLink] = []
    yield made
    for link in made:
        link.close()


def start_link(links: list[SerialLink], url: str, rec: Recorder, **kw: object) -> SerialLink:
    kw.setdefault("backoff", FAST)
    link = SerialLink(url, rec.on_data, rec.on_state, **kw)  # type: ignore[arg-type]
    links.append(link)
    link.start()
    return link


# -- open_port and helpers ---------------------------------------------------------------


def test_open_port_loop_is_8n1_without_flow_control_and_non_blocking() -> None:
    port = open_port("loop://", 115200)
    try:
        assert (port.baudrate, port.bytesize, port.parity, port.stopbits) == (  # type: ignore[attr-defined]
            115200,
            8,
            "N",
            1,
        )
        assert not (port.xonxoff or port.rtscts or port.dsrdtr)  # type: ignore[attr-defined]
        assert port.timeout == 0
        assert port_fileno(port) is None
        assert read_available(port) == b""
        port.write(b"\x7e\x00\x11")
        assert read_available(port) == b"\x7e\x00\x11"
    finally:
        port.close()


@pytest.mark.parametrize("url", ["nosuch://x", "/nonexistent/ttyUSB9", "socket://nohostport"])
def test_open_port_errors_name_the_url(url: str) -> None:
    with pytest.raises(TransportError, match="cannot open") as info:
        open_port(url)
    assert str(info.value).startswith(f"cannot open {url}: ")


def test_open_errors_say_the_reason_once() -> None:
    """pyserial repeats the URL and the errno ("Could not open port socket://...: [Errno
    111] ..."); the message names the URL once and puts the OS's reason right after it."""
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        url = f"socket://127.0.0.1:{s.getsockname()[1]}"
    with pytest.raises(TransportError) as info:
        open_port(url)
    assert str(info.value) == f"cannot open {url}: Connection refused (errno 111)"
    assert isinstance(info.value.__cause__, SerialException)  # the runner reads its errno
    with pytest.raises(TransportError) as info:
        open_port("/nonexistent/ttyUSB9")
    assert str(info.value) == ("cannot open /nonexistent/ttyUSB9: No such file or directory "
                               "(errno 2)")
    assert getattr(info.value.__cause__, "errno", None) == 2


def _raised(outer: str, inner: OSError) -> SerialException:
    """``SerialException(outer)`` raised while handling ``inner``, as pyserial does."""
    try:
        try:
            raise inner
        except OSError:
            raise SerialException(outer)  # implicit chaining, as pyserial raises it
    except SerialException as exc:
        return exc


IO_REASONS = [
    (_raised("Could not open port socket://h:1: [Errno 111] Connection refused",
             ConnectionRefusedError(111, "Connection refused")), "Connection refused (errno 111)"),
    (_raised("read failed: socket disconnected", SerialException("socket disconnected")),
     "socket disconnected"),
    (_raised("read failed: [Errno 104] Connection reset by peer",
             ConnectionResetError(104, "Connection reset by peer")),
     "Connection reset by peer (errno 104)"),
    (SerialException(2, "could not open port /x: [Errno 2] No such file or directory: '/x'"),
     "No such file or directory: '/x' (errno 2)"),
    (SerialException(11, "Could not exclusively lock port /dev/pts/3: [Errno 11] Resource "
                         "temporarily unavailable"),
     "could not exclusively lock it: Resource temporarily unavailable (errno 11)"),
    (OSError(5, "Input/output error"), "Input/output error (errno 5)"),
    (SerialException("write failed: [Errno 5] Input/output error"),
     "Input/output error (errno 5)"),
    (SerialException("Could not configure port: (22, 'Invalid argument')"),
     "Could not configure port: (22, 'Invalid argument')"),
    (SerialException("device reports readiness to read but returned no data"),
     "device reports readiness to read but returned no data"),
    (ValueError("not a valid port number"), "not a valid port number"),
]


@pytest.mark.parametrize(("exc", "reason"), IO_REASONS)
def test_io_reason_drops_pyserials_repetitions(exc: BaseException, reason: str) -> None:
    assert io_reason(exc) == reason


def test_open_port_on_a_pty_and_a_socket_has_a_fileno(
    ptys: list[PtyPeer], server: TcpServer
) -> None:
    peer = PtyPeer()
    ptys.append(peer)
    for url in (peer.path, server.url):
        port = open_port(url)
        try:
            assert isinstance(port_fileno(port), int)
        finally:
            port.close()


def test_a_device_another_program_holds_open_is_refused(ptys: list[PtyPeer]) -> None:
    peer = PtyPeer()
    ptys.append(peer)
    first = open_port(peer.path)
    try:
        with pytest.raises(TransportError, match="exclusively lock") as info:
            open_port(peer.path)  # a second runner beside the service
        assert str(info.value).startswith(f"cannot open {peer.path}: could not exclusively "
                                          "lock it: ")
    finally:
        first.close()
    open_port(peer.path).close()  # free again once the first has closed it


def test_read_available_reports_a_hung_up_pty_instead_of_spinning(ptys: list[PtyPeer]) -> None:
    peer = PtyPeer()
    ptys.append(peer)
    port = open_port(peer.path)
    try:
        peer.send(b"last words")
        assert peer.recv(0) == b""
        fd = port_fileno(port)
        assert fd is not None
        assert select.select([fd], [], [], WAIT_S)[0]
        assert read_available(port) == b"last words"
        peer.unplug()
        assert select.select([fd], [], [], WAIT_S)[0]  # a hang-up reads as "ready"...
        with pytest.raises(TransportError, match="read failed"):
            read_available(port)  # ...and is reported, not returned as b"" forever
    finally:
        port.close()


def test_backoff_doubles_to_a_cap_and_checks_its_parameters() -> None:
    b = Backoff()
    assert [b.delay_s(n) for n in range(1, 9)] == [0.1, 0.2, 0.4, 0.8, 1.6, 3.2, 5.0, 5.0]
    assert b.delay_s(10_000) == 5.0
    for bad in ({"initial_s": 0}, {"factor": 0.5}, {"initial_s": 2.0, "max_s": 1.0}):
        with pytest.raises(TransportError, match="backoff"):
            Backoff(**bad)


# -- SerialLink ------------------------------------------------------------------------


def test_loop_round_trip_with_timestamps_from_the_clock(links: list[SerialLink]) -> None:
    rec = Recorder()
    ticks = itertools.count(100.0, 0.5)
    link = start_link(links, "loop://", rec, clock=lambda: next(ticks))
    rec.wait_state(LinkState.OPEN)
    assert rec.states[0] == (LinkState.CONNECTING, "loop://")
    assert link.write(b"\x7e\x00\x03\x89\x01\x00\x75")
    assert rec.wait_data(7) == b"\x7e\x00\x03\x89\x01\x00\x75"
    assert rec.stamps[0] == 100.0
    assert rec.stamps == [100.0 + 0.5 * i for i in range(len(rec.stamps))]
    assert link.bytes_read == link.bytes_written == 7
    link.close()
    assert rec.states[-1] == (LinkState.CLOSED, "closed")
    assert link.state is LinkState.CLOSED


def test_concurrent_chunked_writes_arrive_whole_and_in_order(links: list[SerialLink]) -> None:
    rec = Recorder()
    link = start_link(links, "loop://", rec)
    rec.wait_state(LinkState.OPEN)
    n_threads, n_writes = 4, 200

    def writer(k: int) -> None:
        for i in range(n_writes):
            assert link.write(f"<{k}:{i:03d}>".encode())

    threads = [threading.Thread(target=writer, args=(k,)) for k in range(n_threads)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(WAIT_S)
    total = n_threads * n_writes * len(b"<0:000>")
    tokens = rec.wait_data(total).decode().strip("<>").split("><")
    assert len(tokens) == n_threads * n_writes  # no write was split by another
    for k in range(n_threads):
        assert [t for t in tokens if t.startswith(f"{k}:")] == [
            f"{k}:{i:03d}" for i in range(n_writes)
        ]


def test_socket_round_trip_and_server_dropping_the_client(
    links: list[SerialLink], server: TcpServer
) -> None:
    rec = Recorder()
    link = start_link(links, server.url, rec)
    rec.wait_state(LinkState.OPEN)
    assert link.write(b"ping")
    assert rec.wait_data(4) == b"ping"
    server.echo = False
    server.send(b"\x7e" * 3000)  # more than one read's worth arrives in chunks
    rec.wait_data(3004)
    server.drop_clients()
    rec.wait_state(LinkState.LOST)
    lost = next(detail for state, detail in rec.states if state is LinkState.LOST)
    # Said once (pyserial's own "read failed: " used to appear twice).
    assert lost.startswith(("read failed: socket disconnected; retry",
                            "read failed: Connection reset by peer (errno 104); retry",
                            "end of stream; retry")), lost
    rec.wait_state(LinkState.OPEN, 2)  # the server still listens: back at once
    server.wait_accepted(2)
    assert link.opens == 2
    server.echo = True
    assert link.write(b"again")
    assert rec.wait_data(3009)[-5:] == b"again"


def test_socket_server_going_away_and_coming_back(links: list[SerialLink]) -> None:
    server = TcpServer()
    port = server.port
    rec = Recorder()
    link = start_link(links, server.url, rec)
    rec.wait_state(LinkState.OPEN)
    server.stop()
    rec.wait_state(LinkState.LOST, 2)  # lost, then at least one failed re-open
    assert link.state is LinkState.LOST
    assert link.write(b"nobody") is False
    assert any("retry" in detail for state, detail in rec.states if state is LinkState.LOST)
    server = TcpServer(port)
    try:
        rec.wait_state(LinkState.OPEN, 2)
        assert link.write(b"back")
        assert rec.wait_data(4) == b"back"
    finally:
        link.close()
        server.stop()


def test_pty_round_trip_unplug_and_replug(
    links: list[SerialLink], ptys: list[PtyPeer], tmp_path: Path
) -> None:
    stable = tmp_path / "ttyXBEE"
    peer = new_pty(ptys, stable)
    rec = Recorder()
    link = start_link(links, str(stable), rec, baudrate=57600)
    rec.wait_state(LinkState.OPEN)
    peer.send(b"\x7e\x11\x13 from radio")
    assert rec.wait_data(14) == b"\x7e\x11\x13 from radio"
    assert link.write(b"\x7d to radio")
    assert peer.recv(10) == b"\x7d to radio"
    peer.unplug()
    rec.wait_state(LinkState.LOST)
    lost_detail = next(d for s, d in rec.states if s is LinkState.LOST)
    assert "read failed" in lost_detail or "end of stream" in lost_detail
    peer2 = new_pty(ptys, stable)
    rec.wait_state(LinkState.OPEN, 2)
    peer2.send(b"again")
    assert rec.wait_data(19)[-5:] == b"again"
    assert link.write(b"ok")
    assert peer2.recv(2) == b"ok"


def test_spy_url_taps_a_pty(links: list[SerialLink], ptys: list[PtyPeer], tmp_path: Path) -> None:
    peer = PtyPeer()
    ptys.append(peer)
    log = tmp_path / "spy.txt"
    rec = Recorder()
    link = start_link(links, f"spy://{peer.path}?file={log}", rec)
    rec.wait_state(LinkState.OPEN)
    peer.send(b"\x7e\x00")
    assert rec.wait_data(2) == b"\x7e\x00"
    link.write(b"\x41")
    assert peer.recv(1) == b"\x41"
    link.close()
    text = log.read_text()
    assert "7E 00" in text and "41" in text


def test_backoff_spaces_failed_attempts(links: list[SerialLink]) -> None:
    rec = Recorder()
    backoff = Backoff(initial_s=0.05, factor=2.0, max_s=0.2)
    start_link(links, f"socket://127.0.0.1:{free_tcp_port()}", rec, backoff=backoff)
    rec.wait_state(LinkState.LOST, 5)
    lost_times = [
        t for (s, _), t in zip(rec.states, rec.state_times, strict=True) if s is LinkState.LOST
    ]
    gaps = [b - a for a, b in itertools.pairwise(lost_times[:5])]
    expected = [0.05, 0.1, 0.2, 0.2]  # after failures 1, 2, 3, 4
    assert all(g >= e * 0.95 for g, e in zip(gaps, expected, strict=True)), gaps
    details = [d for s, d in rec.states if s is LinkState.LOST]
    assert "retry 1 in 0.05 s" in details[0] and "retry 3 in 0.2 s" in details[2]
    assert "127.0.0.1" in details[0]


def test_close_while_waiting_to_reconnect_is_prompt(links: list[SerialLink]) -> None:
    rec = Recorder()
    link = start_link(
        links,
        f"socket://127.0.0.1:{free_tcp_port()}",
        rec,
        backoff=Backoff(initial_s=5.0, max_s=5.0),
    )
    rec.wait_state(LinkState.LOST)
    t0 = time.monotonic()
    link.close()
    assert time.monotonic() - t0 < 1.0
    assert rec.states[-1] == (LinkState.CLOSED, "closed")


def test_close_while_open_on_a_quiet_port_is_prompt(
    links: list[SerialLink], ptys: list[PtyPeer]
) -> None:
    peer = PtyPeer()
    ptys.append(peer)
    for url in ("loop://", peer.path):
        rec = Recorder()
        link = start_link(links, url, rec)
        rec.wait_state(LinkState.OPEN)
        t0 = time.monotonic()
        link.close()
        # The pty reader sleeps in select() with a wake-up pipe (idle timeout 1 s), loop://
        # in read() with a 50 ms timeout: either way close() must not wait for a timeout.
        assert time.monotonic() - t0 < 0.5
        assert link.state is LinkState.CLOSED


def test_links_release_every_descriptor(ptys: list[PtyPeer], server: TcpServer) -> None:
    peer = PtyPeer()
    ptys.append(peer)
    before = len(os.listdir("/proc/self/fd"))
    for url in ("loop://", peer.path, server.url):
        rec = Recorder()
        link = SerialLink(url, rec.on_data, rec.on_state, backoff=FAST)
        link.start()
        rec.wait_state(LinkState.OPEN)
        link.close()
    server.wait_accepted(1)
    server.drop_clients()  # the server's end of the connection is the test's, not the link's
    assert len(os.listdir("/proc/self/fd")) == before


def test_write_is_false_unless_open() -> None:
    rec = Recorder()
    link = SerialLink("loop://", rec.on_data, rec.on_state, backoff=FAST)
    assert link.write(b"x") is False  # not started
    link.start()
    rec.wait_state(LinkState.OPEN)
    assert link.write(b"x") is True
    link.close()
    assert link.write(b"x") is False
    link.close()  # idempotent
    assert rec.count(LinkState.CLOSED) == 1
    with pytest.raises(TransportError, match="already started or closed"):
        link.start()


def test_close_before_start_reports_closed() -> None:
    rec = Recorder()
    link = SerialLink("loop://", rec.on_data, rec.on_state)
    link.close()
    assert rec.states == [(LinkState.CLOSED, "closed")]


def test_context_manager_starts_and_closes() -> None:
    rec = Recorder()
    with SerialLink("loop://", rec.on_data, rec.on_state) as link:
        rec.wait_state(LinkState.OPEN)
        link.write(b"ctx")
        rec.wait_data(3)
    assert link.state is LinkState.CLOSED


def test_a_raising_on_data_stops_the_link_and_says_why(links: list[SerialLink]) -> None:
    rec = Recorder()

    def bad_on_data(data: bytes, t_s: float) -> None:
        raise RuntimeError("decoder bug")

    link = SerialLink("loop://", bad_on_data, rec.on_state, backoff=FAST)
    links.append(link)
    link.start()
    rec.wait_state(LinkState.OPEN)
    link.write(b"boom")
    rec.wait_state(LinkState.CLOSED)
    _state, detail = rec.states[-1]
    assert detail == "on_data raised RuntimeError: decoder bug"
    assert isinstance(link.callback_error, RuntimeError)
    link.close()
    assert link.write(b"more") is False


def test_close_from_inside_a_callback_does_not_deadlock(links: list[SerialLink]) -> None:
    rec = Recorder()
    holder: list[SerialLink] = []

    def on_data(data: bytes, t_s: float) -> None:
        rec.on_data(data, t_s)
        holder[0].close()

    link = SerialLink("loop://", on_data, rec.on_state, backoff=FAST)
    holder.append(link)
    links.append(link)
    link.start()
    rec.wait_state(LinkState.OPEN)
    link.write(b"bye")
    rec.wait_state(LinkState.CLOSED)
    assert rec.data == b"bye"


def test_bad_link_parameters_are_refused() -> None:
    with pytest.raises(TransportError, match="read_timeout_s"):
        SerialLink("loop://", lambda d, t: None, read_timeout_s=0)
    with pytest.raises(TransportError, match="chunk_size"):
        SerialLink("loop://", lambda d, t: None, chunk_size=0)


# -- PolledLink ------------------------------------------------------------------------


def test_polled_loop_round_trip() -> None:
    states: list[tuple[LinkState, str]] = []
    link = PolledLink("loop://", lambda s, d: states.append((s, d)))
    assert link.read_available() == b"" and link.write(b"x") is False
    assert link.service(0.0) is None
    assert states == [(LinkState.OPEN, "loop://")]
    assert link.fileno() is None
    assert link.write(b"\x7e\x7d")
    assert link.read_available() == b"\x7e\x7d"
    assert link.read_available() == b""
    link.close()
    assert link.state is LinkState.CLOSED and link.service(1.0) is None


def test_polled_pty_select_unplug_and_backoff_on_the_callers_clock(
    ptys: list[PtyPeer], tmp_path: Path
) -> None:
    stable = tmp_path / "ttyUWB"
    peer = new_pty(ptys, stable)
    states: list[tuple[LinkState, str]] = []
    link = PolledLink(
        str(stable), lambda s, d: states.append((s, d)), backoff=Backoff(0.125, 2.0, 0.5)
    )  # binary fractions: exact sums
    assert link.service(0.0) is None
    fd = link.fileno()
    assert isinstance(fd, int)
    peer.send(b"range report")
    assert select.select([fd], [], [], WAIT_S)[0]
    assert link.read_available() == b"range report"
    assert link.write(b"cmd") and peer.recv(3) == b"cmd"

    peer.unplug()
    assert select.select([fd], [], [], WAIT_S)[0]
    assert link.read_available() == b""
    assert link.state is LinkState.LOST and link.fileno() is None
    assert link.write(b"x") is False
    # The loss happened "between" clock readings: the first retry is due 0.125 s after the
    # next service() call, and each failed re-open doubles the wait up to 0.5 s.
    assert link.service(10.0) == 0.125
    assert link.service(10.0625) == 0.0625
    waits = [link.service(t) for t in (10.125, 10.375, 10.875, 11.375)]
    assert waits == [0.25, 0.5, 0.5, 0.5]
    assert [s for s, _ in states].count(LinkState.LOST) == 5
    assert link.service(11.5) == 0.375  # not due yet: no attempt

    peer2 = new_pty(ptys, stable)
    assert link.service(11.875) is None
    peer2.send(b"back")  # after the open: pyserial flushes input on open
    assert link.state is LinkState.OPEN and link.opens == 2  # type: ignore[comparison-overlap]
    fd = link.fileno()
    assert fd is not None and select.select([fd], [], [], WAIT_S)[0]
    assert link.read_available() == b"back"
    link.close()


def test_polled_socket_server_gone(server: TcpServer) -> None:
    link = PolledLink(server.url)
    assert link.service(0.0) is None
    fd = link.fileno()
    assert fd is not None
    assert link.write(b"echo me")
    got = b""
    while len(got) < 7:
        assert select.select([fd], [], [], WAIT_S)[0]
        got += link.read_available()
    assert got == b"echo me"
    server.drop_clients()
    assert select.select([fd], [], [], WAIT_S)[0]
    assert link.read_available() == b""
    assert link.state is LinkState.LOST
    link.close()


class WriteFailsPort:
    """Wraps a real port; its writes fail like a USB adapter pulled mid-write."""

    def __init__(self, port: Port, failures: list[int]) -> None:
        self.port = port
        self.failures = failures

    def __getattr__(self, name: str) -> object:
        return getattr(self.port, name)

    def write(self, data: bytes) -> int | None:
        if self.failures and self.failures[0] > 0:
            self.failures[0] -= 1
            raise SerialException("write failed: [Errno 5] Input/output error")
        return self.port.write(data)


def test_a_failed_write_is_a_lost_link_that_reconnects(
    links: list[SerialLink], ptys: list[PtyPeer]
) -> None:
    peer = PtyPeer()
    ptys.append(peer)
    failures = [1]

    def opener(
        url: str, baudrate: int, *, timeout: float | None, write_timeout: float | None
    ) -> Port:
        return WriteFailsPort(
            open_port(url, baudrate, timeout=timeout, write_timeout=write_timeout), failures
        )  # type: ignore[return-value]

    rec = Recorder()
    link = start_link(links, peer.path, rec, opener=opener)
    rec.wait_state(LinkState.OPEN)
    assert link.write(b"lost") is False
    rec.wait_state(LinkState.LOST)  # the quiet pty reader is woken at once, not after 1 s
    assert "write failed" in next(d for s, d in rec.states if s is LinkState.LOST)
    rec.wait_state(LinkState.OPEN, 2)
    assert link.write(b"sent")
    assert peer.recv(4) == b"sent"


def test_polled_failed_write_marks_the_link_lost(ptys: list[PtyPeer]) -> None:
    peer = PtyPeer()
    ptys.append(peer)
    link = PolledLink(peer.path)
    link.service(0.0)
    peer.unplug()
    assert link.write(b"x") is False  # EIO on a pty whose master is gone
    assert link.state is LinkState.LOST and link.fileno() is None
    link.close()
