"""The commander as a pure state machine: arming, modes, offboard loss, auto-disarm."""

from __future__ import annotations

import pytest

from sitl.common.mavlink import MavResult
from sitl.px4.commander import Commander, Health, Reason
from sitl.px4.modes import NavState
from sitl.px4.params import ParamTable

READY = Health(True, True, True, True)
BOOTING = Health(True, False, True, False)
NO_POSITION = Health(True, False, True, True)


def reasons(c: Commander) -> list[Reason]:
    return [n.reason for n in c.drain_notices()]


def test_boots_in_loiter_disarmed() -> None:
    c = Commander(ParamTable())
    assert c.nav_state is NavState.AUTO_LOITER
    assert not c.armed


def test_arming_refused_until_estimator_ready() -> None:
    c = Commander(ParamTable())
    assert c.request_arm(1.0, BOOTING, forced=False) is MavResult.TEMPORARILY_REJECTED
    assert reasons(c) == [Reason.HEALTH]
    # A forced arm over MAVLink still runs the checks.
    assert c.request_arm(1.0, BOOTING, forced=True) is MavResult.TEMPORARILY_REJECTED
    assert c.request_arm(3.5, READY, forced=False) is MavResult.ACCEPTED
    assert c.armed


def test_offboard_accepted_disarmed_without_signal_but_arming_refused() -> None:
    c = Commander(ParamTable())
    assert c.request_mode(NavState.OFFBOARD, 4.0, READY) is MavResult.ACCEPTED
    assert c.nav_state is NavState.OFFBOARD
    assert c.request_arm(4.0, READY, forced=False) is MavResult.TEMPORARILY_REJECTED
    assert Reason.NO_OFFBOARD_SIGNAL in reasons(c)
    c.on_offboard_setpoint(4.05)
    assert c.request_arm(4.1, READY, forced=False) is MavResult.ACCEPTED


def test_offboard_refused_while_armed_without_signal() -> None:
    c = Commander(ParamTable())
    assert c.request_arm(4.0, READY, forced=False) is MavResult.ACCEPTED  # in LOITER
    assert c.request_mode(NavState.OFFBOARD, 4.1, READY) is MavResult.TEMPORARILY_REJECTED
    assert c.nav_state is NavState.AUTO_LOITER


def test_position_mode_needs_position_to_arm() -> None:
    c = Commander(ParamTable())
    assert c.request_arm(4.0, NO_POSITION, forced=False) is MavResult.TEMPORARILY_REJECTED
    assert Reason.NO_LOCAL_POSITION in reasons(c)


def _flying_offboard(params: ParamTable) -> Commander:
    c = Commander(params)
    c.request_mode(NavState.OFFBOARD, 4.0, READY)
    c.on_offboard_setpoint(4.0)
    assert c.request_arm(4.0, READY, forced=False) is MavResult.ACCEPTED
    t = 4.0
    while t < 6.0:
        c.on_offboard_setpoint(t)
        c.update(t, READY, landed=t < 4.5)
        t += 0.02
    assert c.have_taken_off
    return c


def test_offboard_loss_goes_to_position_mode_after_loss_time() -> None:
    c = _flying_offboard(ParamTable())
    last = 5.98
    t = 6.0
    while c.nav_state is NavState.OFFBOARD:
        c.update(t, READY, landed=False)
        t += 0.004
        assert t < 10.0
    # 0.5 s "recent" window + COM_OF_LOSS_T 1 s: PX4 SITL showed 1.3-1.7 s.
    assert 1.3 <= t - last <= 1.7
    assert c.nav_state is NavState.POSCTL
    assert c.failsafe
    assert c.armed
    assert Reason.FAILSAFE in reasons(c)
    # It stays in the failsafe when the stream comes back, until the user switches.
    c.on_offboard_setpoint(t)
    c.update(t + 0.1, READY, landed=False)
    assert c.nav_state is NavState.POSCTL and c.failsafe
    assert c.request_mode(NavState.OFFBOARD, t + 0.2, READY) is MavResult.ACCEPTED
    assert not c.failsafe


@pytest.mark.parametrize(
    ("action", "expected"),
    [(1, NavState.ALTCTL), (3, NavState.AUTO_RTL), (4, NavState.AUTO_LAND),
     (5, NavState.AUTO_LOITER)],
)
def test_offboard_loss_action_follows_com_obl_rc_act(action: int, expected: NavState) -> None:
    p = ParamTable()
    p.set("COM_OBL_RC_ACT", action)
    c = _flying_offboard(p)
    c.update(8.0, READY, landed=False)
    assert c.nav_state is expected


def test_offboard_loss_falls_back_without_position() -> None:
    c = _flying_offboard(ParamTable())
    c.update(8.0, NO_POSITION, landed=False)
    assert c.nav_state is NavState.ALTCTL


def test_offboard_loss_time_is_a_parameter() -> None:
    p = ParamTable()
    p.set("COM_OF_LOSS_T", 3.0)
    c = _flying_offboard(p)
    c.update(8.0, READY, landed=False)
    assert c.nav_state is NavState.OFFBOARD
    c.update(9.6, READY, landed=False)
    assert c.nav_state is NavState.POSCTL


def test_offboard_loss_disarm_action() -> None:
    p = ParamTable()
    p.set("COM_OBL_RC_ACT", 7)
    c = _flying_offboard(p)
    c.update(8.0, READY, landed=False)
    assert not c.armed


def test_disarm_refused_in_air_unless_forced() -> None:
    c = _flying_offboard(ParamTable())
    assert c.request_disarm(6.0, landed=False, forced=False) is MavResult.TEMPORARILY_REJECTED
    assert c.armed
    assert c.request_disarm(6.0, landed=False, forced=True) is MavResult.ACCEPTED
    assert not c.armed


def test_auto_disarm_after_landing_uses_com_disarm_land() -> None:
    c = _flying_offboard(ParamTable())
    t = 6.0
    c.on_offboard_setpoint(t)
    c.update(t, READY, landed=True)
    c.update(t + 1.9, READY, landed=True)
    assert c.armed
    c.update(t + 2.0, READY, landed=True)
    assert not c.armed
    assert Reason.DISARMED_LANDED in reasons(c)


def test_preflight_auto_disarm_when_never_taking_off() -> None:
    c = Commander(ParamTable())
    assert c.request_arm(4.0, READY, forced=False) is MavResult.ACCEPTED
    c.update(13.9, READY, landed=True)
    assert c.armed
    c.update(14.0, READY, landed=True)
    assert not c.armed
    assert Reason.DISARMED_PREFLIGHT in reasons(c)


def _flying_on_battery(params: ParamTable, remaining: float) -> Commander:
    c = _flying_offboard(params)
    c.drain_notices()
    c.on_offboard_setpoint(6.0)
    c.update(6.0, READY, landed=False, battery_remaining=remaining)
    return c


def test_battery_failsafe_lands_at_the_critical_level_as_com_low_bat_act_says() -> None:
    params = ParamTable()
    assert _flying_on_battery(params, 0.10).nav_state is NavState.OFFBOARD  # low: a warning
    warned = _flying_on_battery(params, 0.06)  # PX4's default COM_LOW_BAT_ACT 0: warn only
    assert warned.nav_state is NavState.OFFBOARD
    assert reasons(warned) == [Reason.BATTERY_WARNING]
    params.set("COM_LOW_BAT_ACT", 2)
    landing = _flying_on_battery(params, 0.06)
    assert landing.nav_state is NavState.AUTO_LAND and landing.failsafe
    assert reasons(landing) == [Reason.BATTERY_CRITICAL]
    # the level is latched: a recovering voltage does not take the failsafe back
    landing.update(6.02, READY, landed=False, battery_remaining=0.5)
    assert landing.nav_state is NavState.AUTO_LAND and landing.battery_warning == 2
    params.set("COM_LOW_BAT_ACT", 3)  # return at critical (no position: it lands)...
    assert _flying_on_battery(params, 0.06).nav_state is NavState.AUTO_RTL
    assert _flying_on_battery(params, 0.04).nav_state is NavState.AUTO_LAND  # ...land at emergency
