"""Where a simulated rover serves its host link: a local TCP port or a pseudo-terminal.

``rover-runner --sim`` without a mission plays the rover's side of the XBee: the operator
TUI connects to it exactly as to a real XBee in transparent mode (``socket://127.0.0.1:N``
or the pty's path, both pyserial URLs). These are the server ends; the runner's own serial
ports are opened only by ``link.transport``. Both offer the small surface the loops use:
``fileno()`` to select on, non-blocking ``read_available()``, ``write()`` that never
blocks or raises (False when nobody is connected), ``service()`` (accept a new client),
``close()``. A TCP address that cannot be served on is a ``TransportError`` naming it.
"""

from __future__ import annotations

import contextlib
import os
import socket
import termios
import tty

from rover_tui.errors import TransportError


class TcpHostPort:
    """One client at a time on ``host:port`` (0: the OS picks); a new client replaces the
    old one (the TUI restarted)."""

    def __init__(self, host: str = "127.0.0.1", port: int = 0) -> None:
        self._server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        try:
            self._server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self._server.bind((host, port))
            self._server.listen(2)
        except (OSError, OverflowError) as exc:  # OverflowError: a port beyond 0..65535
            self._server.close()
            reason = getattr(exc, "strerror", None) or str(exc)
            raise TransportError(f"cannot serve on {host}:{port}: {reason}") from exc
        self._server.setblocking(False)
        self.host, self.port = self._server.getsockname()[:2]
        self._client: socket.socket | None = None
        self.clients = 0

    @property
    def url(self) -> str:
        return f"socket://{self.host}:{self.port}"

    @property
    def connected(self) -> bool:
        return self._client is not None

    def fileno(self) -> int:
        return self._client.fileno() if self._client is not None else self._server.fileno()

    def service(self) -> None:
        """Accept a waiting client (replacing the current one)."""
        try:
            conn, _ = self._server.accept()
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            return
        conn.setblocking(False)
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._drop()
        self._client = conn
        self.clients += 1

    def read_available(self) -> bytes:
        if self._client is None:
            self.service()
            return b""
        try:
            data = self._client.recv(4096)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError:
            self._drop()
            return b""
        if not data:
            self._drop()
        return data

    def write(self, data: bytes) -> bool:
        if self._client is None:
            return False
        try:
            self._client.sendall(data)
        except (BlockingIOError, InterruptedError):
            return False
        except OSError:
            self._drop()
            return False
        return True

    def _drop(self) -> None:
        if self._client is not None:
            with contextlib.suppress(OSError):
                self._client.close()
            self._client = None

    def close(self) -> None:
        self._drop()
        with contextlib.suppress(OSError):
            self._server.close()


class PtyHostPort:
    """A pseudo-terminal pair in raw mode; clients open ``path`` (the slave). The runner
    keeps the slave open too, so the master never reads EIO between clients; bytes the
    runner writes while no client reads are dropped once the pty buffer is full."""

    def __init__(self) -> None:
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave, termios.TCSANOW)
        os.set_blocking(self._master, False)
        self.path = os.ttyname(self._slave)

    @property
    def url(self) -> str:
        return self.path

    def fileno(self) -> int:
        return self._master

    def service(self) -> None:
        return

    def read_available(self) -> bytes:
        try:
            return os.read(self._master, 4096)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError:
            return b""

    def write(self, data: bytes) -> bool:
        try:
            os.write(self._master, data)
        except (BlockingIOError, InterruptedError, OSError):
            return False
        return True

    def close(self) -> None:
        for fd in (self._master, self._slave):
            with contextlib.suppress(OSError):
                os.close(fd)
