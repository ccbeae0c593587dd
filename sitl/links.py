"""The simulator's MAVLink endpoints: UDP links, a listening TCP link and its clients.

Framing and addressing only: a link encodes messages with its own sender ids and
sequence, and sends bytes to whoever it serves; what is sent and when is the simulator's
(``sitl.sim``). A UDP link decodes each datagram on its own; a TCP client's bytes are
one stream with its own parser.
"""

from __future__ import annotations

import contextlib
import socket

from sitl.common.console import ConsoleText
from sitl.common.mavlink import Message, mavlink

Address = tuple[str, int]

SIGNATURE_REFUSED = "Invalid signature"
"""pymavlink's BAD_DATA reason for a message its signing refused (``MAVLink.decode``)."""

TCP_BUFFER_MAX = 1 << 22
"""Bytes a TCP client may leave unread before the oldest are dropped."""

MAX_DATAGRAM_BYTES = 8192
"""The most held bytes a UDP link sends in one datagram (whole frames only; a lock-step
step's messages are well under it)."""


def frames_in_datagrams(frames: list[bytes], limit: int = MAX_DATAGRAM_BYTES) -> list[bytes]:
    """Whole frames joined, in order, into as few datagrams of at most ``limit`` bytes as
    will do (a frame longer than that alone). ArduPilot's UDP ports send this way: as many
    whole MAVLink frames as the datagram holds (AP_HAL/utility/packetise.cpp,
    ``mavlink_packetise``)."""
    out: list[bytes] = []
    chunk: list[bytes] = []
    size = 0
    for frame in frames:
        if chunk and size + len(frame) > limit:
            out.append(b"".join(chunk))
            chunk, size = [], 0
        chunk.append(frame)
        size += len(frame)
    if chunk:
        out.append(b"".join(chunk))
    return out


def pack(enc: mavlink.MAVLink, msg: Message) -> bytes:
    """``msg`` framed by encoder ``enc`` (its ids and sequence), which then counts it;
    console text as it is."""
    if isinstance(msg, ConsoleText):
        return msg.data
    b = msg.pack(enc)
    enc.seq = (enc.seq + 1) % 256
    return bytes(b)


class UdpLink:
    """One UDP MAVLink endpoint: socket, encoder, per-datagram decoder, peer."""

    tcp = False

    def __init__(self, name: str, sock: socket.socket, target: Address | None,
                 ids: tuple[int, int]) -> None:
        self.name = name
        self.sock = sock
        self.peer: Address | None = target
        self.learnt = False
        self.enc = mavlink.MAVLink(None, srcSystem=ids[0], srcComponent=ids[1])
        self.dec = mavlink.MAVLink(None)
        self.dec.robust_parsing = True
        self.holding = False
        """Sends are kept (``held``) until ``release``: a lock-step step goes out whole."""
        self.held: list[bytes] = []

    def decode(self, data: bytes) -> tuple[list[Message], bool]:
        """Messages in one datagram and whether the datagram was clean."""
        d = self.dec
        # A datagram stands alone: never let a broken one leave state for the next.
        d.buf = bytearray()
        d.buf_index = 0
        d.expected_length = mavlink.HEADER_LEN_V1 + 2
        try:
            msgs = d.parse_buffer(data) or []
        except Exception:  # pymavlink raises assorted errors on garbage
            return [], False
        good = [m for m in msgs if not isinstance(m, mavlink.MAVLink_bad_data)]
        # refused for its signature: counted by the link's signing, not as noise
        refused = sum(1 for m in msgs if isinstance(m, mavlink.MAVLink_bad_data)
                      and m.reason == SIGNATURE_REFUSED)
        clean = bool(good) or refused > 0
        clean = clean and len(good) + refused == len(msgs) and d.buf_len() == 0
        return [m for m in good if not isinstance(m, mavlink.MAVLink_unknown)], clean

    def encode(self, msg: Message) -> bytes:
        return pack(self.enc, msg)

    @property
    def has_peer(self) -> bool:
        """Whether there is anyone to send to."""
        return self.peer is not None

    def send(self, data: bytes) -> None:
        """Send one datagram to the peer, or hold it (OSError passes through)."""
        if self.holding:
            self.held.append(data)
        elif self.peer is not None:
            self.sock.sendto(data, self.peer)

    def release(self) -> int:
        """Send what is held in as few datagrams as will do (``frames_in_datagrams``);
        returns how many were sent. OSError passes through (what was held is gone)."""
        held, self.held = self.held, []
        if not held or self.peer is None:
            return 0
        datagrams = frames_in_datagrams(held)
        for data in datagrams:
            self.sock.sendto(data, self.peer)
        return len(datagrams)


class TcpClient:
    """One connected TCP client: its socket, stream parser and unsent bytes."""

    def __init__(self, sock: socket.socket, addr: Address) -> None:
        self.sock = sock
        self.addr = addr
        self.dec = mavlink.MAVLink(None)
        self.dec.robust_parsing = True
        self.out = bytearray()

    def flush(self) -> None:
        """Send what the socket takes now (OSError passes through)."""
        while self.out:
            try:
                n = self.sock.send(self.out)
            except (BlockingIOError, InterruptedError):
                break
            del self.out[:n]


class TcpLink:
    """A listening MAVLink TCP port (ArduPilot SITL's SERIAL0): what it sends goes to
    every connected client; each client's bytes are parsed as one stream."""

    tcp = True

    def __init__(self, name: str, sock: socket.socket, ids: tuple[int, int]) -> None:
        self.name = name
        self.sock = sock
        self.enc = mavlink.MAVLink(None, srcSystem=ids[0], srcComponent=ids[1])
        self.clients: list[TcpClient] = []
        self.holding = False
        """Sends are queued but not written until ``release``: one write per step."""

    def encode(self, msg: Message) -> bytes:
        return pack(self.enc, msg)

    @property
    def has_peer(self) -> bool:
        """Whether a client is connected."""
        return bool(self.clients)

    def send(self, data: bytes) -> None:
        """Queue ``data`` for every client and send what goes; a client whose socket
        fails is dropped, one that does not read loses the oldest bytes."""
        for c in list(self.clients):
            c.out += data
            if len(c.out) > TCP_BUFFER_MAX:
                del c.out[: len(c.out) - TCP_BUFFER_MAX]
        if not self.holding:
            self.release()

    def release(self) -> int:
        """Write what each client has queued (as much as its socket takes); returns 0
        (a stream has no datagrams to count)."""
        for c in list(self.clients):
            try:
                c.flush()
            except OSError:
                self.drop(c)
        return 0

    def drop(self, client: TcpClient) -> None:
        """Forget a client (it left or its socket failed)."""
        if client in self.clients:
            self.clients.remove(client)
        with contextlib.suppress(OSError):
            client.sock.close()
