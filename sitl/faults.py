"""Faults of the vehicle's own parts, by sim time: the FCU's companion link, the gripper
controller, the battery. A scenario's optional ``faults`` section:

    faults:
      fcu_link:                      # the onboard (companion) MAVLink link, both ways
        loss: [{window: [12.0, 17.0], share: 0.1}]     # a share of messages lost
        corrupt: [{window: [12.0, 17.0], share: 0.1}]  # a share of datagrams garbled
                                                        # (to the FCU: failing its CRC)
        cut: [[12.0, 15.0]]                             # nothing gets through
      gripper:
        unplugged_s: 14.0            # the controller's USB serial goes away for good
        silent: [[14.0, 86400.0]]    # the controller hangs: reads nothing, says nothing
      battery:
        drops: [{at_s: 14.0, remaining: 0.06}]  # the pack's charge falls to this at once
                                                # (a cell failing), or over ``over_s``

A lock-step simulator's clock (the client's step tokens and the TIMESYNC requests and
answers that say a step is complete) is the simulation's time base, not the link's
traffic: it passes every fault, as a real companion's clock goes on when its link is cut.
What the tokens carry (the setpoint in a SET_ATTITUDE_TARGET) is lost like the rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

Window = tuple[float, float]


@dataclass(frozen=True)
class LinkFault:
    """A share (0..1) of the link's traffic lost or corrupted within ``window`` (s)."""

    window: Window
    share: float

    def __post_init__(self) -> None:
        if not self.window[1] > self.window[0]:
            raise ValueError(f"fault window {list(self.window)} must end after it starts")
        if not 0.0 < self.share <= 1.0:
            raise ValueError(f"fault share must be in (0, 1], got {self.share}")


@dataclass(frozen=True)
class BatteryDrop:
    """From ``at_s`` (s) the pack's state of charge falls to ``remaining`` (0..1): at once
    (``over_s`` 0: a cell failing), or linearly over ``over_s`` (s: a pack running out)."""

    at_s: float
    remaining: float
    over_s: float = 0.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.remaining <= 1.0:
            raise ValueError(f"battery drop remaining must be in [0, 1], got {self.remaining}")
        if self.over_s < 0.0:
            raise ValueError(f"battery drop over_s must be >= 0, got {self.over_s}")

    def charge_at(self, t_s: float, start: float) -> float | None:
        """The charge the drop sets at ``t_s`` (s) from ``start`` (the charge at
        ``at_s``), or None before it."""
        if t_s < self.at_s:
            return None
        if self.over_s <= 0.0 or t_s >= self.at_s + self.over_s:
            return self.remaining
        f = (t_s - self.at_s) / self.over_s
        return start + f * (self.remaining - start)


@dataclass(frozen=True)
class FaultParams:
    """Every fault of a scenario (none by default)."""

    link_loss: tuple[LinkFault, ...] = ()
    link_corrupt: tuple[LinkFault, ...] = ()
    link_cut: tuple[Window, ...] = ()
    gripper_unplugged_s: float | None = None
    gripper_silent: tuple[Window, ...] = ()
    battery_drops: tuple[BatteryDrop, ...] = ()

    def __post_init__(self) -> None:
        for w in (*self.link_cut, *self.gripper_silent):
            if not w[1] > w[0]:
                raise ValueError(f"fault window {list(w)} must end after it starts")


def _inside(windows: tuple[Window, ...], t_s: float) -> bool:
    return any(a <= t_s < b for a, b in windows)


CORRUPT_BYTES_MAX = 3
"""A corrupted datagram has 1 to this many of its bytes replaced by random ones."""


class LinkFaults:
    """The FCU link's faults at sim time; seeded, one generator per direction, drawn only
    inside a fault's window (so a flight without faults draws nothing)."""

    def __init__(self, params: FaultParams, rng: np.random.Generator) -> None:
        self._p = params
        self._rng_in, self._rng_out = rng.spawn(2)
        self.lost_in = 0
        self.lost_out = 0
        self.corrupted_out = 0
        self.active = bool(params.link_loss or params.link_corrupt or params.link_cut)

    def _share(self, faults: tuple[LinkFault, ...], t_s: float) -> float:
        return max((f.share for f in faults if f.window[0] <= t_s < f.window[1]), default=0.0)

    def _lost(self, rng: np.random.Generator, t_s: float) -> bool:
        if _inside(self._p.link_cut, t_s):
            return True
        share = self._share(self._p.link_loss, t_s)
        return share > 0.0 and float(rng.random()) < share

    def lose_inbound(self, t_s: float) -> bool:
        """Whether a message from the companion at ``t_s`` (s) is lost (counted)."""
        if not self.active:
            return False
        lost = self._lost(self._rng_in, t_s)
        if not lost:
            # a garbled frame fails the FCU's CRC check: lost to it
            share = self._share(self._p.link_corrupt, t_s)
            lost = share > 0.0 and float(self._rng_in.random()) < share
        self.lost_in += lost
        return lost

    def outbound(self, t_s: float, data: bytes) -> bytes | None:
        """The datagram ``data`` as it reaches the companion at ``t_s`` (s): None if lost,
        else as sent or with 1..``CORRUPT_BYTES_MAX`` bytes replaced."""
        if not self.active:
            return data
        rng = self._rng_out
        if self._lost(rng, t_s):
            self.lost_out += 1
            return None
        share = self._share(self._p.link_corrupt, t_s)
        if share <= 0.0 or float(rng.random()) >= share or not data:
            return data
        garbled = bytearray(data)
        for _ in range(int(rng.integers(1, CORRUPT_BYTES_MAX + 1))):
            i = int(rng.integers(len(garbled)))
            # never the byte it was: a corrupted datagram differs
            garbled[i] = (garbled[i] + int(rng.integers(1, 256))) % 256
        self.corrupted_out += 1
        return bytes(garbled)


def gripper_silent(params: FaultParams, t_s: float) -> bool:
    """Whether the gripper controller is hung at ``t_s`` (s)."""
    return _inside(params.gripper_silent, t_s)
