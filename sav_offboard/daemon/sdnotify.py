"""A small client of systemd's notify protocol (sd_notify(3)).

The service manager passes a unix datagram socket in ``NOTIFY_SOCKET``: a file-system
path, or a name in the abstract namespace written with a leading ``@``. Each message is
one datagram of newline-separated ``KEY=VALUE`` assignments (``READY=1``,
``WATCHDOG=1``, ``STATUS=...``, ``STOPPING=1``). Outside systemd (no ``NOTIFY_SOCKET``)
every call is a no-op, so the daemon calls it unconditionally.

Sending never raises: a lost notification must not take the flight loop down. The
result says whether the datagram left.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Mapping


def _socket_address(raw: str) -> str | bytes | None:
    """Map a NOTIFY_SOCKET value to an AF_UNIX address, or None if not a unix socket."""
    if raw.startswith("@"):
        # Abstract namespace: '@' stands for the leading NUL byte.
        return b"\0" + raw[1:].encode()
    if raw.startswith("/"):
        return raw
    # Other schemes (e.g. 'vsock:') are not unix sockets; this client does not speak them.
    return None


class Notifier:
    """A notify client bound to one environment (``os.environ`` by default).

    The socket is opened on the first send and kept, so a watchdog ping at a few Hz
    costs one ``sendto``.
    """

    def __init__(self, env: Mapping[str, str] | None = None) -> None:
        self._env = os.environ if env is None else env
        self._sock: socket.socket | None = None
        self._address: str | bytes | None = None
        self.failures = 0
        """Datagrams that could not be sent (socket gone, refused)."""

    @property
    def enabled(self) -> bool:
        """True when NOTIFY_SOCKET names a unix socket."""
        return _socket_address(self._env.get("NOTIFY_SOCKET", "")) is not None

    def notify(self, message: str) -> bool:
        """Send ``message`` (e.g. ``"READY=1"`` or ``"STATUS=hovering"``) to systemd.

        Returns True if the datagram was sent, False when disabled or on failure.
        """
        address = _socket_address(self._env.get("NOTIFY_SOCKET", ""))
        if address is None:
            return False
        try:
            if self._sock is None or address != self._address:
                self.close()
                self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
                # Never wait: a datagram socket whose reader has fallen behind blocks the
                # sender once its queue is full, and the sender is the flight loop (seen
                # with a reader that stopped reading: the lock-step loop hung in sendto).
                self._sock.setblocking(False)
                self._address = address
            self._sock.sendto(message.encode(), address)
        except OSError:
            self.failures += 1
            self.close()
            return False
        return True

    def ready(self, status: str | None = None) -> bool:
        """Tell systemd that start-up is finished (``READY=1``, optional STATUS)."""
        return self.notify("READY=1" if status is None else f"READY=1\nSTATUS={status}")

    def watchdog(self) -> bool:
        """Ping the watchdog (``WATCHDOG=1``)."""
        return self.notify("WATCHDOG=1")

    def status(self, text: str) -> bool:
        """Set the one-line status shown by ``systemctl status``."""
        return self.notify("STATUS=" + text.replace("\n", " "))

    def stopping(self) -> bool:
        """Tell systemd that shutdown has begun (``STOPPING=1``)."""
        return self.notify("STOPPING=1")

    def watchdog_interval_s(self) -> float | None:
        """The watchdog timeout in seconds, or None when no watchdog is set for us.

        Reads WATCHDOG_USEC; when WATCHDOG_PID is set it must be this process's pid.
        Ping at half this interval or faster (sd_watchdog_enabled(3)).
        """
        return watchdog_interval_s(self._env)

    def close(self) -> None:
        """Close the socket (it is reopened by the next send)."""
        if self._sock is not None:
            self._sock.close()
            self._sock = None


def watchdog_interval_s(env: Mapping[str, str] | None = None) -> float | None:
    """The watchdog timeout in seconds from WATCHDOG_USEC / WATCHDOG_PID, or None.

    None when WATCHDOG_USEC is unset, not a positive integer, or WATCHDOG_PID names
    another process.
    """
    env = os.environ if env is None else env
    usec_text = env.get("WATCHDOG_USEC")
    if not usec_text:
        return None
    pid_text = env.get("WATCHDOG_PID")
    if pid_text:
        try:
            if int(pid_text) != os.getpid():
                return None
        except ValueError:
            return None
    try:
        usec = int(usec_text)
    except ValueError:
        return None
    return usec / 1e6 if usec > 0 else None


_default = Notifier()


def notify(message: str) -> bool:
    """Send ``message`` with the process-wide notifier (NOTIFY_SOCKET from os.environ)."""
    return _default.notify(message)
