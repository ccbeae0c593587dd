"""Payloads rigidly fixed to the vehicle, and the schedule that adds and removes them.

A payload is a mass at an offset from the vehicle's own CoG; attaching one moves the
combined CoG (the rotors then pull off-centre: a torque), raises the mass and changes
the inertia (parallel-axis theorem).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Protocol


@dataclass(frozen=True)
class Payload:
    """A rigid payload.

    mass_kg: kg. offset_frd_m: its CoG relative to the vehicle's own CoG, m, FRD.
    inertia_kg_m2: its own principal moments about its CoG along FRD axes, kg m^2
    (a point mass when all zero).
    """

    name: str
    mass_kg: float
    offset_frd_m: tuple[float, float, float]
    inertia_kg_m2: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if not (self.mass_kg > 0 and math.isfinite(self.mass_kg)):
            raise ValueError(f"payload {self.name!r}: mass_kg must be > 0")
        if len(self.offset_frd_m) != 3 or not all(math.isfinite(v) for v in self.offset_frd_m):
            raise ValueError(f"payload {self.name!r}: offset_frd_m must be 3 finite numbers")
        if len(self.inertia_kg_m2) != 3 or any(i < 0 for i in self.inertia_kg_m2):
            raise ValueError(f"payload {self.name!r}: inertia_kg_m2 must be 3 numbers >= 0")


@dataclass(frozen=True)
class MassProperties:
    """Mass, CoG and inertia of the vehicle with its payloads.

    mass_kg: total, kg. cog_frd_m: combined CoG relative to the vehicle's own CoG, m, FRD.
    inertia_kg_m2: 3x3 inertia about the combined CoG, row-major nested tuples, kg m^2.
    """

    mass_kg: float
    cog_frd_m: tuple[float, float, float]
    inertia_kg_m2: tuple[tuple[float, float, float], ...]


def combine_mass_properties(
    mass_kg: float, inertia_diag_kg_m2: Sequence[float], payloads: Iterable[Payload]
) -> MassProperties:
    """Combine a body (CoG at the origin, principal axes along FRD) with payloads."""
    items = [(mass_kg, (0.0, 0.0, 0.0), tuple(inertia_diag_kg_m2))]
    items += [(p.mass_kg, p.offset_frd_m, p.inertia_kg_m2) for p in payloads]
    total = sum(m for m, _, _ in items)
    c = tuple(sum(m * r[k] for m, r, _ in items) / total for k in range(3))
    inertia = [[0.0] * 3 for _ in range(3)]
    for m, r, diag in items:
        d = [r[k] - c[k] for k in range(3)]
        d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
        for a in range(3):
            inertia[a][a] += diag[a]
            for b in range(3):
                inertia[a][b] += m * ((d2 if a == b else 0.0) - d[a] * d[b])
    return MassProperties(
        total, (c[0], c[1], c[2]), tuple((row[0], row[1], row[2]) for row in inertia)
    )


class PayloadAction(enum.Enum):
    """What a scheduled payload event does."""

    ATTACH = "attach"
    DETACH = "detach"


@dataclass(frozen=True)
class PayloadEvent:
    """At ``t_s`` (s), attach ``payload`` or detach the payload named ``name``."""

    t_s: float
    action: PayloadAction
    name: str
    payload: Payload | None = None

    def __post_init__(self) -> None:
        if not (self.t_s >= 0 and math.isfinite(self.t_s)):
            raise ValueError("payload event t_s must be >= 0")
        if (self.action is PayloadAction.ATTACH) != (self.payload is not None):
            raise ValueError("an attach event needs a payload, a detach event none")


class PayloadCarrier(Protocol):
    """What the schedule needs from a plant."""

    def attach_payload(
        self,
        name: str,
        mass_kg: float,
        offset_frd_m: Sequence[float],
        inertia_kg_m2: Sequence[float] | None = None,
    ) -> None: ...

    def detach_payload(self, name: str) -> None: ...


class PayloadSchedule:
    """Applies payload events in time order; call ``apply`` after every plant step."""

    def __init__(self, events: Iterable[PayloadEvent]) -> None:
        # sorted() is stable: events at the same time keep their file order.
        self._events = sorted(events, key=lambda e: e.t_s)
        self._next = 0

    @property
    def pending(self) -> tuple[PayloadEvent, ...]:
        """Events not applied yet, in order."""
        return tuple(self._events[self._next :])

    def apply(self, plant: PayloadCarrier, t_s: float) -> list[PayloadEvent]:
        """Apply every event due at or before ``t_s`` (s) to ``plant``; return them."""
        done: list[PayloadEvent] = []
        while self._next < len(self._events) and self._events[self._next].t_s <= t_s + 1e-9:
            ev = self._events[self._next]
            self._next += 1
            if ev.payload is not None:
                p = ev.payload
                plant.attach_payload(p.name, p.mass_kg, p.offset_frd_m, p.inertia_kg_m2)
            else:
                plant.detach_payload(ev.name)
            done.append(ev)
        return done
