"""A LiPo pack: open-circuit voltage from the state of charge, sag from the current.

Pure floats, no numpy: the plant calls it once per step.
"""

from __future__ import annotations

from dataclasses import dataclass

# A typical LiPo cell's resting voltage against its state of charge.
_DEFAULT_OCV_SOC: tuple[float, ...] = (0.0, 0.05, 0.10, 0.20, 0.40, 0.60, 0.80, 0.90, 1.0)
_DEFAULT_OCV_CELL_V: tuple[float, ...] = (3.27, 3.50, 3.60, 3.70, 3.78, 3.87, 4.00, 4.08, 4.20)


@dataclass(frozen=True)
class BatteryParams:
    """The vehicle's battery (a 4S 2200 mAh LiPo by default)."""

    cells: int = 4
    """Cells in series."""
    capacity_mah: float = 2200.0
    """Usable capacity, mAh."""
    internal_resistance_ohm: float = 0.045
    """Pack resistance, ohm (wiring and ESCs included): the sag under load."""
    initial_remaining: float = 1.0
    """State of charge at start, 0..1."""
    idle_current_a: float = 0.8
    """Current drawn with the motors stopped (flight controller, companion, gripper), A."""
    ocv_soc: tuple[float, ...] = _DEFAULT_OCV_SOC
    """State-of-charge points of the cell's open-circuit curve, increasing, 0..1."""
    ocv_cell_v: tuple[float, ...] = _DEFAULT_OCV_CELL_V
    """Cell open-circuit voltage at each ``ocv_soc`` point, V."""
    ideal: bool = False
    """An ideal source: the voltage stays at the starting open-circuit voltage (tests)."""

    def __post_init__(self) -> None:
        if self.cells < 1:
            raise ValueError("battery cells must be >= 1")
        if self.capacity_mah <= 0:
            raise ValueError("battery capacity_mah must be > 0")
        if self.internal_resistance_ohm < 0:
            raise ValueError("battery internal_resistance_ohm must be >= 0")
        if not 0.0 <= self.initial_remaining <= 1.0:
            raise ValueError("battery initial_remaining must be in [0, 1]")
        if self.idle_current_a < 0:
            raise ValueError("battery idle_current_a must be >= 0")
        if len(self.ocv_soc) != len(self.ocv_cell_v) or len(self.ocv_soc) < 2:
            raise ValueError("battery ocv_soc and ocv_cell_v need the same length >= 2")
        if any(b <= a for a, b in zip(self.ocv_soc, self.ocv_soc[1:], strict=False)):
            raise ValueError("battery ocv_soc must increase")
        if self.ocv_soc[0] != 0.0 or self.ocv_soc[-1] != 1.0:
            raise ValueError("battery ocv_soc must run from 0 to 1")


@dataclass(frozen=True)
class BatteryState:
    """What a battery monitor would read: terminal voltage (V), current (A), remaining
    charge (0..1) and charge used (mAh)."""

    voltage_v: float
    current_a: float
    remaining: float
    consumed_mah: float


class BatteryModel:
    """State of charge integrated from the current; terminal voltage = OCV - I R."""

    def __init__(self, params: BatteryParams) -> None:
        self._p = params
        self._segment_hint = len(params.ocv_soc) - 1
        self._capacity_as = params.capacity_mah * 3.6
        self._remaining = params.initial_remaining
        self._current_a = params.idle_current_a
        self._ocv0_v = self.open_circuit_v(params.initial_remaining)
        self._voltage_v = self._terminal_v()

    def open_circuit_v(self, remaining: float) -> float:
        """Pack open-circuit voltage (V) at state of charge ``remaining`` (0..1)."""
        soc, ocv = self._p.ocv_soc, self._p.ocv_cell_v
        r = min(1.0, max(0.0, remaining))
        i = self._segment_hint
        # The charge moves slowly: try the last segment before searching (the first i
        # with r <= soc[i] is the hint whenever soc[i - 1] < r <= soc[i]).
        if not (soc[i - 1] < r <= soc[i]):
            for i in range(1, len(soc)):
                if r <= soc[i]:
                    break
            else:
                return self._p.cells * ocv[-1]
            self._segment_hint = i
        f = (r - soc[i - 1]) / (soc[i] - soc[i - 1])
        return self._p.cells * (ocv[i - 1] + f * (ocv[i] - ocv[i - 1]))

    def step(self, load_current_a: float, dt_s: float) -> None:
        """Draw ``load_current_a`` (A, motors only; the idle current is added) for ``dt_s``."""
        self._current_a = max(0.0, load_current_a) + self._p.idle_current_a
        used = self._current_a * dt_s / self._capacity_as
        self._remaining = max(0.0, self._remaining - used)
        self._voltage_v = self._terminal_v()

    def set_remaining(self, remaining: float) -> None:
        """The state of charge falls (or is set) to ``remaining`` (0..1) at once: a cell
        failing, a pack that was never full. The voltage follows from the curve."""
        self._remaining = min(1.0, max(0.0, remaining))
        self._voltage_v = self._terminal_v()

    @property
    def voltage_v(self) -> float:
        """Terminal voltage now, V."""
        return self._voltage_v

    @property
    def state(self) -> BatteryState:
        """The battery now."""
        consumed = (self._p.initial_remaining - self._remaining) * self._p.capacity_mah
        return BatteryState(self._voltage_v, self._current_a, self._remaining, consumed)

    def _terminal_v(self) -> float:
        if self._p.ideal:
            return self._ocv0_v
        v = self.open_circuit_v(self._remaining) - self._current_a * self._p.internal_resistance_ohm
        return max(0.0, v)
