"""The soft gripper's controller, simulated behind a pseudo-terminal.

Two parts, as in every protocol module here:
- ``GripperModel``: the pneumatics and the line protocol with no I/O and no clock. The
  caller passes time in (``step(dt_s)``) and lines in (``handle_line``), takes replies and
  status lines out.
- ``GripperDevice``: a thin adapter that owns a pty pair. A client opens the slave path
  with pyserial (115200 8N1, like the real controller's USB serial port) and talks the
  protocol in docs/gripper-protocol.md; the simulator calls ``poll(t_s)`` with simulation
  time, in lock-step or in real time.

Pneumatics: the pulse width sets the pressure regulator's target (piecewise linear
between the rest, open and closed points); the finger pressure follows it to first
order, with separate time constants for inflating and deflating.
"""

from __future__ import annotations

import contextlib
import enum
import errno
import fcntl
import math
import os
import struct
import termios
import time
import tty
from dataclasses import dataclass
from pathlib import Path

import numpy as np

PROTOCOL_VERSION = 1
FIRMWARE_NAME = "sav-gripper-sim"
MAX_LINE_BYTES = 64
STALE_BYTES = 2048
"""Unread bytes at the client's side beyond which older output is discarded."""


class GripperState(enum.Enum):
    """What the controller reports in its status line."""

    REST = "REST"
    """Rest pulse width (800 us), pressure settled: valves idle, fingers passively open."""
    OPEN = "OPEN"
    """Deflating pulse width (above rest, up to 1200 us), settled: fingers spread open."""
    PARTIAL = "PARTIAL"
    """Between open and closed (1200..1600 us exclusive), settled: partly inflated."""
    CLOSED = "CLOSED"
    """Closed pulse width (1600 us), settled: fingers fully inflated (grasping)."""
    INFLATING = "INFLATING"
    """Pressure rising towards the target."""
    DEFLATING = "DEFLATING"
    """Pressure falling towards the target."""


@dataclass(frozen=True)
class GripperParams:
    """The gripper controller and its pneumatics."""

    pwm_rest_us: int = 800
    """Pulse width at rest (regulator idle), us."""
    pwm_open_us: int = 1200
    """Pulse width for fully open (deflated, vacuum), us."""
    pwm_closed_us: int = 1600
    """Pulse width for fully closed (inflated), us."""
    pressure_rest_kpa: float = 0.0
    """Finger gauge pressure at rest, kPa."""
    pressure_open_kpa: float = -20.0
    """Finger gauge pressure fully open (vacuum spreads the fingers), kPa."""
    pressure_closed_kpa: float = 60.0
    """Finger gauge pressure fully inflated, kPa."""
    tau_inflate_s: float = 1.3
    """Time constant of the pressure when rising, s (inflation takes seconds)."""
    tau_deflate_s: float = 0.9
    """Time constant of the pressure when falling, s."""
    settle_band_kpa: float = 3.0
    """Within this of the target the pressure counts as settled, kPa."""
    status_rate_hz: float = 10.0
    """Rate of the unsolicited status line, Hz."""
    pressure_noise_std_kpa: float = 0.2
    """Noise of the reported pressure (the sensor), kPa; the true pressure is noiseless."""

    def __post_init__(self) -> None:
        if not self.pwm_rest_us < self.pwm_open_us < self.pwm_closed_us:
            raise ValueError("gripper pulse widths must be rest < open < closed")
        if not self.pressure_open_kpa < self.pressure_closed_kpa:
            raise ValueError("gripper pressure_open_kpa must be < pressure_closed_kpa")
        if self.tau_inflate_s <= 0 or self.tau_deflate_s <= 0:
            raise ValueError("gripper time constants must be > 0")
        if self.settle_band_kpa <= 0:
            raise ValueError("gripper settle_band_kpa must be > 0")
        if self.status_rate_hz <= 0:
            raise ValueError("gripper status_rate_hz must be > 0")
        if self.pressure_noise_std_kpa < 0:
            raise ValueError("gripper pressure_noise_std_kpa must be >= 0")


class GripperModel:
    """The controller's behaviour: pressure dynamics and the line protocol. Pure."""

    def __init__(self, params: GripperParams, rng: np.random.Generator | None = None) -> None:
        self._p = params
        self._rng = rng
        self._pwm_us = params.pwm_rest_us
        self._pressure_kpa = params.pressure_rest_kpa
        self._target_kpa = params.pressure_rest_kpa

    @property
    def params(self) -> GripperParams:
        return self._p

    @property
    def pwm_us(self) -> int:
        """The pulse width now commanded, us."""
        return self._pwm_us

    @property
    def pressure_kpa(self) -> float:
        """True finger gauge pressure now, kPa (what grasping physics uses)."""
        return self._pressure_kpa

    @property
    def target_kpa(self) -> float:
        """Pressure the regulator drives towards, kPa."""
        return self._target_kpa

    @property
    def state(self) -> GripperState:
        """The reported state now."""
        p = self._p
        err = self._pressure_kpa - self._target_kpa
        if err < -p.settle_band_kpa:
            return GripperState.INFLATING
        if err > p.settle_band_kpa:
            return GripperState.DEFLATING
        if self._pwm_us == p.pwm_rest_us:
            return GripperState.REST
        if self._pwm_us <= p.pwm_open_us:
            return GripperState.OPEN
        if self._pwm_us >= p.pwm_closed_us:
            return GripperState.CLOSED
        return GripperState.PARTIAL

    def target_for_pwm(self, pwm_us: float) -> float:
        """Regulator target (kPa) for a pulse width (us) within rest..closed."""
        p = self._p
        if pwm_us <= p.pwm_open_us:
            f = (pwm_us - p.pwm_rest_us) / (p.pwm_open_us - p.pwm_rest_us)
            return p.pressure_rest_kpa + f * (p.pressure_open_kpa - p.pressure_rest_kpa)
        f = (pwm_us - p.pwm_open_us) / (p.pwm_closed_us - p.pwm_open_us)
        return p.pressure_open_kpa + f * (p.pressure_closed_kpa - p.pressure_open_kpa)

    def set_pwm(self, pwm_us: int) -> None:
        """Command a pulse width (us); ValueError outside rest..closed."""
        p = self._p
        if not p.pwm_rest_us <= pwm_us <= p.pwm_closed_us:
            raise ValueError(f"{pwm_us} outside {p.pwm_rest_us}..{p.pwm_closed_us}")
        self._pwm_us = int(pwm_us)
        self._target_kpa = self.target_for_pwm(pwm_us)

    def step(self, dt_s: float) -> None:
        """Advance the pneumatics by ``dt_s`` (s), exactly (first order)."""
        if dt_s <= 0.0:
            return
        err = self._pressure_kpa - self._target_kpa
        tau = self._p.tau_inflate_s if err < 0.0 else self._p.tau_deflate_s
        self._pressure_kpa = self._target_kpa + err * math.exp(-dt_s / tau)

    def status_line(self) -> str:
        """The status line ``P <kPa> <STATE>`` (no newline); reported pressure is noisy."""
        p = self._pressure_kpa
        if self._rng is not None and self._p.pressure_noise_std_kpa > 0:
            p += float(self._rng.standard_normal()) * self._p.pressure_noise_std_kpa
        return f"P {p:.1f} {self.state.value}"

    def handle_line(self, line: str) -> str | None:
        """Answer one received line (without its newline); None for a blank line."""
        text = line.strip()
        if not text:
            return None
        if len(text) > MAX_LINE_BYTES:
            return "ERR syntax: line too long"
        if not text.isascii() or not text.isprintable():
            return "ERR syntax: not printable ASCII"
        words = text.split()
        cmd = words[0].upper()
        if cmd == "PWM":
            if len(words) != 2:
                return "ERR syntax: usage PWM <us>"
            arg = words[1]
            if not arg.isdigit():
                return f"ERR syntax: pulse width {arg!r} is not a whole number of us"
            us = int(arg)
            p = self._p
            if not p.pwm_rest_us <= us <= p.pwm_closed_us:
                return f"ERR range: {us} outside {p.pwm_rest_us}..{p.pwm_closed_us}"
            self.set_pwm(us)
            return f"OK {us}"
        if cmd == "STATUS" and len(words) == 1:
            return self.status_line()
        if cmd == "VERSION" and len(words) == 1:
            return f"VERSION {FIRMWARE_NAME} {PROTOCOL_VERSION}"
        return f"ERR unknown: {words[0][:16]}"


class GripperDevice:
    """The model behind a pty pair; the client opens ``slave_path`` (or ``link_path``).

    ``delivery_wait_s`` > 0 (lock-step): after writing, wait up to that long (wall) for the
    bytes to be readable on the client's side. The kernel hands pty bytes over in its own
    time, so without the wait a line written before a step's UDP streams could reach the
    client after them on a loaded machine, and a run would not repeat itself.
    """

    def __init__(
        self,
        model: GripperModel,
        link_path: str | os.PathLike[str] | None = None,
        t0_s: float = 0.0,
        delivery_wait_s: float = 0.0,
    ) -> None:
        self._model = model
        self._delivery_wait_s = delivery_wait_s
        self._master_fd, self._slave_fd = os.openpty()
        # Raw: no echo, no newline translation, as on a real UART. The slave stays open
        # here so the client can close and reopen without the master seeing EIO.
        tty.setraw(self._slave_fd)
        os.set_blocking(self._master_fd, False)
        self.slave_path = os.ttyname(self._slave_fd)
        self.link_path: Path | None = None
        if link_path is not None:
            self.link_path = Path(link_path)
            if self.link_path.is_symlink():
                self.link_path.unlink()
            self.link_path.symlink_to(self.slave_path)
        self._rx = bytearray()
        self._t_s = t0_s
        self._period_s = 1.0 / model.params.status_rate_hz
        self._next_status_s = (math.floor(t0_s / self._period_s + 1e-9) + 1) * self._period_s
        self.dropped_bytes = 0
        self._closed = False
        self.unplugged = False
        """The controller's USB serial went away (``unplug``): the port is gone, the
        pneumatics hold their last pressure."""
        self.silent = False
        """The controller hangs: it reads nothing and says nothing (its pneumatics go on)."""

    @property
    def model(self) -> GripperModel:
        return self._model

    @property
    def master_fd(self) -> int:
        """The master side (readable when the client wrote), for select/add_reader."""
        return self._master_fd

    @property
    def path(self) -> str:
        """Where a client should open the port: the symlink if any, else the slave."""
        return str(self.link_path) if self.link_path is not None else self.slave_path

    def poll(self, t_s: float) -> None:
        """Advance to simulation time ``t_s`` (s): status lines due by then, then the
        replies to whatever the client wrote. Never blocks."""
        if self._closed:
            return
        if self.silent:
            if t_s > self._t_s:
                self._model.step(t_s - self._t_s)
                self._t_s = t_s
            self._next_status_s = max(self._next_status_s, t_s)
            return
        out: list[str] = []
        while self._next_status_s <= t_s + 1e-9:
            self._model.step(self._next_status_s - self._t_s)
            self._t_s = self._next_status_s
            out.append(self._model.status_line())
            self._next_status_s += self._period_s
        if t_s > self._t_s:
            self._model.step(t_s - self._t_s)
            self._t_s = t_s
        lines, overflow = self._read_lines()
        for line in lines:
            reply = self._model.handle_line(line)
            if reply is not None:
                out.append(reply)
        if overflow:
            out.append("ERR syntax: line too long")
        if out:
            self._write(("\n".join(out) + "\n").encode("ascii"))

    def unplug(self) -> None:
        """The USB cable is pulled: the port closes under its client (which reads EOF or
        EIO, as from a real tty whose device went away) and its path is gone."""
        self.unplugged = True
        self.close()

    def close(self) -> None:
        """Close both ends and remove the symlink."""
        if self._closed:
            return
        self._closed = True
        for fd in (self._master_fd, self._slave_fd):
            with contextlib.suppress(OSError):
                os.close(fd)
        if self.link_path is not None and self.link_path.is_symlink():
            self.link_path.unlink()

    def __enter__(self) -> GripperDevice:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _read_lines(self) -> tuple[list[str], bool]:
        while True:
            try:
                chunk = os.read(self._master_fd, 4096)
            except BlockingIOError:
                break
            except OSError as e:  # EIO: nobody has the slave open
                if e.errno == errno.EIO:
                    break
                raise
            if not chunk:
                break
            self._rx += chunk
        lines: list[str] = []
        while True:
            i = self._rx.find(b"\n")
            if i < 0:
                break
            raw = bytes(self._rx[:i])
            del self._rx[: i + 1]
            lines.append(raw.decode("ascii", errors="replace").rstrip("\r"))
        overflow = len(self._rx) > 4 * MAX_LINE_BYTES
        if overflow:
            # A client that never sends a newline: discard what it sent and say so.
            self._rx.clear()
        return lines, overflow

    def _unread(self) -> int:
        """Bytes waiting on the client's side of the pty."""
        try:
            raw = fcntl.ioctl(self._slave_fd, termios.FIONREAD, b"\0\0\0\0")
        except OSError:
            return 0
        return int(struct.unpack("i", raw)[0])

    def _write(self, data: bytes) -> None:
        # A UART keeps only a small FIFO: what nobody read is gone. Without this a client
        # opening the port late would first get minutes of stale status lines.
        unread = self._unread()
        if unread > STALE_BYTES:
            termios.tcflush(self._slave_fd, termios.TCIFLUSH)
            self.dropped_bytes += unread
            unread = 0
        view = memoryview(data)
        while view:
            try:
                n = os.write(self._master_fd, view)
            except BlockingIOError:
                # Nobody reads: the bytes are lost, as on a UART.
                self.dropped_bytes += len(view)
                return
            view = view[n:]
        if self._delivery_wait_s > 0:
            self._wait_delivered(unread, len(data))

    def _wait_delivered(self, unread_before: int, written: int) -> None:
        deadline = time.monotonic() + self._delivery_wait_s
        while time.monotonic() < deadline:
            now_unread = self._unread()
            # all there, or the client is reading (and so sees them in order anyway)
            if now_unread >= unread_before + written or now_unread < unread_before:
                return
            time.sleep(20e-6)
