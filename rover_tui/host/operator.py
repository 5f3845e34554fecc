"""The live session's plumbing on the caller's thread: session, connection, log, sim rover.

``OperatorLink`` is what the TUI holds for the live rover. It feeds the bytes the
connection's reader thread handed over (``received``) and the port's states
(``port_state``) into the ``HostSession`` and the session recorder; ``tick`` polls the
session (heartbeats, retries, e-stop resends) and writes its outgoing bytes; ``act``
runs an operator action and writes its frames at once (an e-stop does not wait for the
next tick). With a simulated rover it waits for the runner's URL without blocking and
then connects. No Textual here: the app passes a ``connect`` function that builds a
``Connection`` whose callbacks post messages.
"""

from __future__ import annotations

from collections.abc import Callable
from datetime import datetime
from typing import TypeVar

from rover_tui.config import Settings
from rover_tui.host.connection import BytesCallback, Connection, StateCallback
from rover_tui.host.recorder import LogHeader, RecorderError, SessionRecorder, key_id
from rover_tui.host.session import SOFTWARE_VERSION, HostSession
from rover_tui.host.sim_rover import SimRover, SimRoverError, start_pose_args
from rover_tui.host.view import EventSource, RoverView
from rover_tui.link.hostlink import LogLevel
from rover_tui.link.transport import LinkState, Opener, open_port
from rover_tui.nav.types import Pose2D

__all__ = ["OperatorLink", "build_operator_link"]

T = TypeVar("T")


class OperatorLink:
    """See the module docstring. ``url`` or ``sim`` says where the rover is."""

    def __init__(
        self,
        session: HostSession,
        connect: Callable[[str], Connection],
        *,
        url: str | None = None,
        sim: SimRover | None = None,
        recorder: Callable[[str], SessionRecorder | None] | None = None,
    ) -> None:
        if (url is None) == (sim is None):
            raise ValueError("OperatorLink needs exactly one of a URL or a simulated rover")
        self.session = session
        self._connect = connect
        self._url = url
        self._sim = sim
        self._make_recorder = recorder
        self._recorder: SessionRecorder | None = None
        self._connection: Connection | None = None
        self._closed = False
        self._sim_exit_noted = False
        self.bytes_in = 0
        self.bytes_out = 0

    @property
    def url(self) -> str | None:
        return self._url if self._url is not None else (self._sim.url if self._sim else None)

    @property
    def sim(self) -> SimRover | None:
        return self._sim

    @property
    def connection(self) -> Connection | None:
        return self._connection

    @property
    def recorder(self) -> SessionRecorder | None:
        return self._recorder

    @property
    def waiting_for_sim(self) -> bool:
        return self._connection is None and self._sim is not None and not self._closed

    def start(self, now_s: float) -> None:
        """Connect now (a URL) or start the simulated rover (connects in ``tick``)."""
        if self._sim is not None:
            try:
                self._sim.start()
            except SimRoverError as exc:
                self._sim_failed(exc, now_s)
                return
            self.session.note("starting the simulated rover", now_s, code="SIM",
                              source=EventSource.LINK)
            self.session.transport_changed(LinkState.CONNECTING, "starting the simulated "
                                           "rover", now_s)
        else:
            assert self._url is not None
            self._open(self._url, now_s)

    def _sim_failed(self, exc: SimRoverError, now_s: float) -> None:
        self._closed = True
        self.session.note(str(exc), now_s, code="SIM", source=EventSource.LINK,
                          level=LogLevel.ERROR)
        self.session.transport_changed(LinkState.CLOSED, str(exc), now_s)

    def _open(self, url: str, now_s: float) -> None:
        self.session.set_url(url)
        if self._make_recorder is not None:
            try:
                self._recorder = self._make_recorder(url)
            except RecorderError as exc:
                self._recording_failed(exc, now_s)
        self._connection = self._connect(url)
        self._connection.start()

    def _recording_failed(self, exc: RecorderError, now_s: float) -> None:
        self._recorder = None
        self.session.note(f"session recording stopped: {exc}", now_s, code="LOG",
                          source=EventSource.LINK, level=LogLevel.ERROR)

    def _record(self, fn: Callable[[SessionRecorder], None], now_s: float) -> None:
        if self._recorder is None:
            return
        try:
            fn(self._recorder)
        except RecorderError as exc:
            self._recording_failed(exc, now_s)

    # --- From the connection (already on this thread) -----------------------------------

    def received(self, data: bytes, t_s: float) -> None:
        self.bytes_in += len(data)
        self._record(lambda r: r.rx(data, t_s), t_s)
        self.session.receive(data, t_s)

    def port_state(self, state: LinkState, detail: str, t_s: float) -> None:
        self._record(lambda r: r.port(state, detail, t_s), t_s)
        self.session.transport_changed(state, detail, t_s)

    # --- Driving ---------------------------------------------------------------------

    def tick(self, now_s: float) -> None:
        """Poll the session and write what it has to send; connect a started sim rover."""
        if self.waiting_for_sim:
            assert self._sim is not None
            try:
                url = self._sim.poll_url()
            except SimRoverError as exc:
                self._sim_failed(exc, now_s)
                url = None
            if url is not None:
                self.session.note(f"simulated rover serving {url}", now_s, code="SIM",
                                  source=EventSource.LINK)
                self._open(url, now_s)
        elif (self._sim is not None and self._connection is not None and not self._closed
              and not self._sim_exit_noted and not self._sim.running):
            self._sim_exit_noted = True
            tail = self._sim.output().strip().splitlines()[-1:] or ["(no output)"]
            self.session.note(f"the simulated rover exited: {tail[0]}", now_s, code="SIM",
                              source=EventSource.LINK, level=LogLevel.ERROR)
        self.session.poll(now_s)
        self.flush(now_s)

    def flush(self, now_s: float) -> None:
        out = self.session.outgoing()
        conn = self._connection
        for data in out:
            if conn is not None and conn.write(data):
                self.bytes_out += len(data)
                self._record(_tx(data, now_s), now_s)

    def act(self, action: Callable[[HostSession], T], now_s: float) -> T:
        """Run ``action(session)`` (which may raise ``ActionRefused``), then send."""
        result = action(self.session)
        self.flush(now_s)
        return result

    def view(self, now_s: float) -> RoverView:
        return self.session.view(now_s)

    def close(self) -> None:
        """Close the port, the log and the simulated rover (idempotent)."""
        self._closed = True
        conn, self._connection = self._connection, None
        if conn is not None:
            conn.close()
        rec, self._recorder = self._recorder, None
        try:
            if rec is not None:
                rec.close()
        finally:
            if self._sim is not None:
                self._sim.stop()


def _tx(data: bytes, now_s: float) -> Callable[[SessionRecorder], None]:
    return lambda rec: rec.tx(data, now_s)


def build_operator_link(
    settings: Settings,
    key: bytes,
    *,
    on_bytes: BytesCallback,
    on_state: StateCallback,
    clock: Callable[[], float],
    started: datetime,
    sim_start: Pose2D | None = None,
    opener: Opener = open_port,
) -> OperatorLink:
    """The live link ``settings`` describe: a simulated rover or a port, recorded to
    ``settings.logs_dir`` unless ``settings.record`` is off. ``on_bytes``/``on_state`` run
    on the reader thread (the app passes functions that post messages). ``sim_start``
    places a simulated rover (the opened mission's start), unless ``sim_args`` already
    give a ``--sim-config``."""
    start_s = clock()
    session = HostSession(key, start_s=start_s, api_mode=settings.api_mode,
                          rover_id=settings.rover_id, url=settings.link_url or "")

    def connect(url: str) -> Connection:
        return Connection(url, on_bytes=on_bytes, on_state=on_state, baudrate=settings.baud,
                          clock=clock, opener=opener)

    def recorder(url: str) -> SessionRecorder:
        header = LogHeader(started.isoformat(timespec="seconds"), url, settings.api_mode,
                           key_id(key), SOFTWARE_VERSION)
        return SessionRecorder.create(settings.logs_dir, header, start_s=start_s,
                                      started=started)

    sim = None
    if settings.simulated:
        sim_args = ["--key-file", str(settings.effective_key_file())]
        if settings.site_file is not None:
            sim_args += ["--site", str(settings.site_file)]
        if sim_start is not None and "--sim-config" not in settings.sim_args:
            sim_args += start_pose_args(sim_start, settings.state_dir)
        sim = SimRover([*sim_args, *settings.sim_args])
    return OperatorLink(session, connect, url=settings.link_url, sim=sim,
                        recorder=recorder if settings.record else None)
