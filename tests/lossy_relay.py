"""A lossy UDP relay for fault tests: real sockets on 127.0.0.1, a seeded share dropped.

    with LossyRelay(upstream=("127.0.0.1", 14550), drop=0.2, seed=1) as relay:
        # point the client (e.g. a SITL's --gcs-target) at ("127.0.0.1", relay.port)
        relay.cut()      # the link goes dark both ways
        relay.restore()  # and comes back

The client side is ``relay.port``: datagrams arriving there go to ``upstream`` from the
relay's own upstream socket, and what ``upstream`` sends back goes to the client address
last heard from. Either end may speak first on its side (an upstream datagram before any
client is known is dropped and counted). Each direction draws from its own generator
spawned from ``seed``, so the drop pattern of one direction does not depend on how the
two interleave. One thread serves both sockets.
"""

from __future__ import annotations

import contextlib
import selectors
import socket
import threading
from dataclasses import dataclass
from types import TracebackType

import numpy as np

Address = tuple[str, int]

_TO_UPSTREAM = 0
_TO_CLIENT = 1


@dataclass
class RelayStats:
    """Datagrams per direction: forwarded, dropped at random, dropped while cut, and
    upstream datagrams with no client to go to."""

    to_upstream: int = 0
    to_client: int = 0
    dropped_to_upstream: int = 0
    dropped_to_client: int = 0
    cut_to_upstream: int = 0
    cut_to_client: int = 0
    no_client: int = 0


class LossyRelay:
    """Forward UDP both ways between a client and ``upstream``, dropping ``drop`` of it.

    host/port: where the client side binds (port 0: any free one, see ``port``).
    drop: probability in [0, 1) that a datagram is dropped, each direction alike.
    seed: seeds the generators (one per direction).
    """

    def __init__(self, upstream: Address, drop: float = 0.2, seed: int = 1,
                 host: str = "127.0.0.1", port: int = 0) -> None:
        if not 0.0 <= drop < 1.0:
            raise ValueError(f"drop must be in [0, 1), got {drop}")
        self.upstream = upstream
        self.drop = drop
        self.stats = RelayStats()
        children = np.random.SeedSequence(seed).spawn(2)
        self._rng = [np.random.Generator(np.random.PCG64(s)) for s in children]
        self._client_sock = self._bind(host, port)
        self._upstream_sock = self._bind(host, 0)
        self._client: Address | None = None
        self._cut = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()

    @staticmethod
    def _bind(host: str, port: int) -> socket.socket:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind((host, port))
        s.setblocking(False)
        return s

    @property
    def port(self) -> int:
        """The client-side port (where the client sends)."""
        return int(self._client_sock.getsockname()[1])

    @property
    def upstream_port(self) -> int:
        """The local port datagrams to ``upstream`` leave from."""
        return int(self._upstream_sock.getsockname()[1])

    @property
    def is_cut(self) -> bool:
        """Whether the link is cut."""
        return self._cut.is_set()

    def cut(self) -> None:
        """Drop everything, both ways, until ``restore``."""
        self._cut.set()

    def restore(self) -> None:
        """Forward again (with the random drop share)."""
        self._cut.clear()

    def start(self) -> LossyRelay:
        """Serve in a daemon thread; returns self."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._serve, name="lossy-relay", daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread and close both sockets (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
            self._thread = None
        self._client_sock.close()
        self._upstream_sock.close()

    def __enter__(self) -> LossyRelay:
        return self.start()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.stop()

    def _dropped(self, direction: int) -> bool:
        # Always draw, cut or not, so that cutting does not shift the pattern after it.
        draw = float(self._rng[direction].random())
        return draw < self.drop

    def _serve(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self._client_sock, selectors.EVENT_READ, _TO_UPSTREAM)
        sel.register(self._upstream_sock, selectors.EVENT_READ, _TO_CLIENT)
        try:
            while not self._stop.is_set():
                for key, _ in sel.select(0.05):
                    self._drain(key.data)
        finally:
            sel.close()

    def _drain(self, direction: int) -> None:
        src = self._client_sock if direction == _TO_UPSTREAM else self._upstream_sock
        st = self.stats
        while True:
            try:
                data, addr = src.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return  # e.g. ICMP port unreachable reported on the next read
            if direction == _TO_UPSTREAM:
                self._client = (addr[0], addr[1])
                dest: Address | None = self.upstream
                out = self._upstream_sock
            else:
                dest = self._client
                out = self._client_sock
            lost = self._dropped(direction)
            with self._lock:
                if self._cut.is_set():
                    if direction == _TO_UPSTREAM:
                        st.cut_to_upstream += 1
                    else:
                        st.cut_to_client += 1
                    continue
                if dest is None:
                    st.no_client += 1
                    continue
                if lost:
                    if direction == _TO_UPSTREAM:
                        st.dropped_to_upstream += 1
                    else:
                        st.dropped_to_client += 1
                    continue
                if direction == _TO_UPSTREAM:
                    st.to_upstream += 1
                else:
                    st.to_client += 1
            # Nobody listening at dest yet is a lost datagram, as on a real link.
            with contextlib.suppress(OSError):
                out.sendto(data, dest)
