"""Pure parts of the ArduCopter personality: SET_ATTITUDE_TARGET interpretation and
GUID_TIMEOUT, the arming checks' timeline, the motor output stage and the ESC curve."""

from __future__ import annotations

import math

import pytest

from sitl.ardupilot.arming import ArmRefusal, ArmState, BootTimeline, arm_refusal
from sitl.ardupilot.guided import AngleCommand, AngleTarget, Rejection, interpret_attitude_target
from sitl.ardupilot.modes import CopterMode
from sitl.ardupilot.motors import DesiredSpool, EscModel, MotorParams, Motors, SpoolState

LEVEL = (1.0, 0.0, 0.0, 0.0)


def _cmd(thrust: float, options: int = 0, mask: int = 7,
         q: tuple[float, float, float, float] = LEVEL) -> AngleCommand | Rejection:
    return interpret_attitude_target(q, (0.1, 0.2, 0.3), thrust, mask, options, 2.5, 1.5)


@pytest.mark.parametrize(("thrust", "climb"), [
    (0.5, 0.0), (0.75, 1.25), (1.0, 2.5), (1.7, 2.5), (0.25, -0.75), (0.0, -1.5), (-1.0, -1.5),
])
def test_thrust_is_a_climb_rate_without_guid_option_8(thrust: float, climb: float) -> None:
    c = _cmd(thrust)
    assert isinstance(c, AngleCommand) and not c.use_thrust
    assert c.climb_m_s == pytest.approx(climb)


def test_thrust_is_throttle_with_guid_option_8_and_the_rejections() -> None:
    c = _cmd(0.42, options=8)
    assert isinstance(c, AngleCommand) and c.use_thrust and c.thrust == pytest.approx(0.42)
    assert c.w_frd == (0.0, 0.0, 0.0)  # type_mask 7: the body rates are ignored
    assert _cmd(0.5, mask=0).w_frd == (0.1, 0.2, 0.3)  # type: ignore[union-attr]
    assert _cmd(0.5, mask=64) is Rejection.THROTTLE_IGNORED
    assert _cmd(0.5, mask=3) is Rejection.MIXED_RATES
    assert _cmd(0.5, q=(1.002, 0.0, 0.0, 0.0)) is Rejection.NON_UNIT_QUATERNION
    assert isinstance(_cmd(0.5, q=(1.0009, 0.0, 0.0, 0.0)), AngleCommand)
    rates = _cmd(0.5, mask=128)
    assert isinstance(rates, AngleCommand) and rates.q_ned_frd is None


def test_guid_timeout_holds_then_levels_for_good() -> None:
    rolled = (math.cos(0.1), math.sin(0.1), 0.0, 0.0)
    target = AngleTarget(AngleCommand(rolled, (0.0, 0.0, 0.0), True, 0.0, 0.3), 10.0)
    assert target.current(12.9, 3.0, LEVEL).q_ned_frd == rolled
    later = target.current(13.1, 3.0, LEVEL)
    assert later.q_ned_frd == LEVEL and not later.use_thrust and later.climb_m_s == 0.0
    assert target.current(20.0, 3.0, LEVEL).q_ned_frd == LEVEL


def _state(t: float, check: int = 1, mode: CopterMode = CopterMode.GUIDED_NOGPS,
           position: bool = False) -> ArmState:
    return ArmState(t, check, mode, 1, position, True, 0.5, 30.0, 16.5, 0.0)


def test_arming_timeline_and_what_forcing_skips() -> None:
    tl = BootTimeline()
    assert arm_refusal(_state(1.0), False, tl) is ArmRefusal.EKF_NOT_STARTED
    assert arm_refusal(_state(5.9), True, tl) is ArmRefusal.AHRS_NOT_HEALTHY
    assert arm_refusal(_state(6.1, check=0), False, tl) is None
    assert arm_refusal(_state(6.1), False, tl) is ArmRefusal.ACCELS_INCONSISTENT
    assert arm_refusal(_state(6.1), True, tl) is None  # 2989: only the mandatory checks
    assert arm_refusal(_state(23.1), False, tl) is None
    assert arm_refusal(_state(30.0, mode=CopterMode.GUIDED), True, tl) is \
        ArmRefusal.NEED_POSITION
    assert arm_refusal(_state(30.0, mode=CopterMode.GUIDED, position=True), False, tl) is None


def test_true_hover_throttle_differs_from_the_belief() -> None:
    """With compensation at a 16.4 V pack, the throttle that gives the plant its hover
    command (0.486 at 16.4 V) is not the scenario's 0.50."""
    m = Motors(MotorParams(bat_volt_max=16.8, bat_volt_min=13.2), EscModel())
    m.armed = m.interlock = True

    def plant_cmd(throttle: float) -> float:
        m.set_throttle(throttle, 0.0)
        m.desired = DesiredSpool.THROTTLE_UNLIMITED
        for _ in range(400):
            m.output(0.004, (0.0, 0.0, 0.0), 16.4)
        assert m.spool is SpoolState.THROTTLE_UNLIMITED
        return m.plant_commands()[0]

    lo, hi = 0.3, 0.7
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if plant_cmd(mid) < 0.486 else (lo, mid)
    assert 0.46 < lo < 0.49
    assert plant_cmd(0.2) < plant_cmd(0.4) < plant_cmd(0.6)  # monotonic, near linear
    assert plant_cmd(0.6) - plant_cmd(0.4) == pytest.approx(plant_cmd(0.4) - plant_cmd(0.2),
                                                             rel=0.25)


def test_spool_states_after_arming() -> None:
    m = Motors()
    m.armed = True
    m.interlock = False  # the arming delay
    m.desired = DesiredSpool.GROUND_IDLE
    m.output(0.004, (0.0, 0.0, 0.0), 16.0)
    assert m.spool is SpoolState.SHUT_DOWN and m.actuators == (0.0, 0.0, 0.0, 0.0)
    m.interlock = True
    for _ in range(250):
        m.desired = DesiredSpool.GROUND_IDLE  # the vehicle asks every loop, as ArduCopter
        m.output(0.004, (0.0, 0.0, 0.0), 16.0)
    assert m.spool is SpoolState.GROUND_IDLE
    assert m.actuators[0] == pytest.approx(0.10)  # MOT_SPIN_ARM
    assert m.plant_commands() == (0.0, 0.0, 0.0, 0.0)  # idling rotors give no thrust
    m.desired = DesiredSpool.THROTTLE_UNLIMITED
    m.set_throttle(0.5, 0.0)
    steps = 0
    while m.spool is not SpoolState.THROTTLE_UNLIMITED:
        m.output(0.004, (0.0, 0.0, 0.0), 16.0)
        steps += 1
    assert 0.3 <= steps * 0.004 <= 0.5  # spin-min reached, then the ceiling to 0.5
