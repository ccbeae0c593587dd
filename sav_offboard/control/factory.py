"""The one call every controller answers, and the one place that knows which controller
class flies which ``ControllerKind``."""

from __future__ import annotations

from typing import Protocol

from sav_offboard.config.control import ControllerKind, CoreConfig
from sav_offboard.control.reference import Reference
from sav_offboard.control.types import AttitudeThrustCommand, VehicleState
from sav_offboard.frames import FloatArray


class Controller(Protocol):
    """One control step of any controller."""

    def command(
        self, state: VehicleState, reference: Reference, t_s: float, d_ned: FloatArray
    ) -> AttitudeThrustCommand:
        """The command for ``state`` to follow ``reference`` at time ``t_s`` (s, on the
        reference's clock), with the disturbance ``d_ned`` (3,), m/s^2, NED (zeros: none).
        Never raises on bad numbers: a safe command says why instead (``status``)."""
        ...

    def reset(self) -> None:
        """Forget what the controller carries between steps (integrators, a solver's
        iterate): the next command starts afresh."""
        ...


def make_controller(kind: ControllerKind, core: CoreConfig) -> Controller:
    """The controller of ``kind`` with the ``pid`` or ``nmpc`` section of ``core``.

    DOMPC and NMPC are the same NMPC; they differ in whether the observer's estimate is
    fed to it (``feeds_disturbance``). The NMPC is imported only when it flies: its
    import brings in the solver stack.
    """
    if kind is ControllerKind.PID:
        from sav_offboard.control.pid import PidController

        return PidController(core.pid)
    from sav_offboard.control.nmpc import Nmpc

    return Nmpc(core.nmpc)


def feeds_disturbance(kind: ControllerKind) -> bool:
    """Whether the observer's d_ned is given to the controller (else zeros: it still runs
    and is logged)."""
    return kind is ControllerKind.DOMPC
