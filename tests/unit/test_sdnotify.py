"""sd_notify client against a real unix datagram socket standing in for systemd."""

from __future__ import annotations

import os
import socket
from collections.abc import Iterator
from pathlib import Path

import pytest

from sav_offboard.daemon import sdnotify
from sav_offboard.daemon.sdnotify import Notifier, watchdog_interval_s


@pytest.fixture
def path_socket(tmp_path: Path) -> Iterator[tuple[socket.socket, str]]:
    path = str(tmp_path / "notify.sock")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(path)
    sock.settimeout(2.0)
    yield sock, path
    sock.close()


def test_sends_each_message_as_one_datagram(path_socket: tuple[socket.socket, str]) -> None:
    sock, path = path_socket
    n = Notifier({"NOTIFY_SOCKET": path})
    assert n.enabled
    assert n.ready(status="flying")
    assert n.watchdog()
    assert n.status("two\nlines")
    assert n.stopping()
    got = [sock.recv(4096) for _ in range(4)]
    assert got == [b"READY=1\nSTATUS=flying", b"WATCHDOG=1", b"STATUS=two lines", b"STOPPING=1"]
    n.close()


def test_abstract_namespace_address() -> None:
    name = f"sav-offboard-test-{os.getpid()}"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(b"\0" + name.encode())
    sock.settimeout(2.0)
    try:
        n = Notifier({"NOTIFY_SOCKET": "@" + name})
        assert n.notify("READY=1")
        assert sock.recv(4096) == b"READY=1"
        n.close()
    finally:
        sock.close()


def test_noop_without_notify_socket() -> None:
    n = Notifier({})
    assert not n.enabled
    assert not n.notify("READY=1")
    assert n.failures == 0


def test_module_notify_uses_process_environment(
    path_socket: tuple[socket.socket, str], monkeypatch: pytest.MonkeyPatch
) -> None:
    sock, path = path_socket
    monkeypatch.setenv("NOTIFY_SOCKET", path)
    assert sdnotify.notify("WATCHDOG=1")
    assert sock.recv(4096) == b"WATCHDOG=1"
    monkeypatch.delenv("NOTIFY_SOCKET")
    assert not sdnotify.notify("WATCHDOG=1")


def test_vanished_socket_is_a_counted_failure_not_an_exception(tmp_path: Path) -> None:
    path = str(tmp_path / "gone.sock")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(path)
    n = Notifier({"NOTIFY_SOCKET": path})
    assert n.notify("READY=1")
    sock.close()
    os.unlink(path)
    assert not n.notify("WATCHDOG=1")
    assert n.failures == 1


def test_unsupported_scheme_is_disabled() -> None:
    assert not Notifier({"NOTIFY_SOCKET": "vsock:2:1234"}).enabled


@pytest.mark.parametrize(
    ("env", "expected"),
    [
        ({}, None),
        ({"WATCHDOG_USEC": "3000000"}, 3.0),
        ({"WATCHDOG_USEC": "500000", "WATCHDOG_PID": str(os.getpid())}, 0.5),
        ({"WATCHDOG_USEC": "500000", "WATCHDOG_PID": str(os.getpid() + 1)}, None),
        ({"WATCHDOG_USEC": "0"}, None),
        ({"WATCHDOG_USEC": "soon"}, None),
        ({"WATCHDOG_USEC": "500000", "WATCHDOG_PID": "me"}, None),
    ],
)
def test_watchdog_interval(env: dict[str, str], expected: float | None) -> None:
    assert watchdog_interval_s(env) == expected
    assert Notifier(env).watchdog_interval_s() == expected


def test_a_reader_that_stopped_reading_never_blocks_the_sender(
    path_socket: tuple[socket.socket, str],
) -> None:
    _, path = path_socket  # bound, never read: its queue fills
    n = Notifier({"NOTIFY_SOCKET": path})
    sent = sum(n.notify(f"STATUS=landing {k}") for k in range(2000))  # returns, every time
    assert 0 < sent < 2000 and n.failures == 2000 - sent
