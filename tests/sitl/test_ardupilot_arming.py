"""Arming the ArduCopter personality over TCP: the delays after boot, refusals and their
texts, the 2 s arming delay, auto-disarm, forced disarm, GUIDED without a position."""

from __future__ import annotations

from tests.sitl.helpers import GUIDED, GUIDED_NOGPS, MAV, ApPilot, running_ap_sim

ARM = MAV.MAV_CMD_COMPONENT_ARM_DISARM


def _arm_when_possible(p: ApPilot, every_s: float = 0.5, limit_s: float = 40.0) -> float:
    """Ask to arm every ``every_s`` until accepted; returns the FCU time of acceptance."""
    while p.t_s < limit_s:
        ack = p.ack(ARM, 1)
        if ack.result == MAV.MAV_RESULT_ACCEPTED:
            return p.t_s
        assert ack.result == MAV.MAV_RESULT_FAILED
        p.run_for(every_s)
    raise AssertionError("never armed")


def test_guided_nogps_arms_about_23_s_after_boot_with_the_default_checks() -> None:
    with running_ap_sim() as (_sim, conn):
        p = ApPilot(conn)
        p.wait_ready()
        assert p.set_mode(GUIDED_NOGPS).result == MAV.MAV_RESULT_ACCEPTED
        t_armed = _arm_when_possible(p)
        assert 23.0 <= t_armed <= 23.8
        texts = p.texts()
        assert "PreArm: AHRS: Not healthy" in texts
        assert "PreArm: Accels inconsistent" in texts
        assert "Arming motors" in texts


def test_arming_check_0_arms_after_6_s_and_the_motors_wait_2_s() -> None:
    with running_ap_sim() as (sim, conn):
        p = ApPilot(conn)
        p.wait_ready()
        p.set_param("ARMING_CHECK", 0)
        p.set_param("GUID_OPTIONS", 8)  # thrust is thrust
        p.set_mode(GUIDED_NOGPS)
        p.interval(36, 50.0)  # SERVO_OUTPUT_RAW
        t_armed = _arm_when_possible(p, every_s=0.25)
        assert 6.0 <= t_armed <= 6.4
        # Thrust 0.8 asked for at once: nothing moves for 2 s, then the rotors spin up.
        p.thrust = 0.8
        p.type_mask = 7
        p.run_until(lambda q: q.t_s >= t_armed + 1.9, 200)
        outs = [m for m in p.log if m.get_type() == "SERVO_OUTPUT_RAW"
                and t_armed * 1e6 < m.time_usec < (t_armed + 1.9) * 1e6]
        assert outs and {m.servo1_raw for m in outs} == {1000}
        assert sim.plant.on_ground
        p.run_until(lambda q: q.t_s >= t_armed + 2.8, 200)
        late = [m for m in p.log if m.get_type() == "SERVO_OUTPUT_RAW"][-1]
        assert late.servo1_raw > 1700
        assert not sim.plant.on_ground


def test_refusals_auto_disarm_and_forced_disarm() -> None:
    with running_ap_sim() as (sim, conn):
        p = ApPilot(conn)
        p.wait_ready()
        p.set_param("ARMING_CHECK", 0)
        p.run_for(5.0)
        # GUIDED is selectable while disarmed, but arming there needs a position.
        assert p.set_mode(GUIDED).result == MAV.MAV_RESULT_ACCEPTED
        mark = len(p.log)
        assert p.ack(ARM, 1).result == MAV.MAV_RESULT_FAILED
        p.step()
        assert "PreArm: Need Position Estimate" in p.texts(mark)
        assert p.ack(ARM, 1, 2989).result == MAV.MAV_RESULT_FAILED  # mandatory, even forced
        # In GUIDED_NOGPS it arms; once armed, GUIDED is refused without a position.
        p.set_mode(GUIDED_NOGPS)
        assert p.ack(ARM, 1).result == MAV.MAV_RESULT_ACCEPTED
        mark = len(p.log)
        assert p.set_mode(GUIDED).result == MAV.MAV_RESULT_FAILED
        p.step()
        assert "Mode change to GUIDED failed: requires position" in p.texts(mark)
        assert sim.fcu.mode == GUIDED_NOGPS
        # Never taking off, it disarms itself DISARM_DELAY (10 s) after arming.
        t_armed = p.t_s
        p.run_until(lambda q: not sim.fcu.armed, 1200)
        assert 9.9 <= p.t_s - t_armed <= 10.2
        p.step()
        assert "Disarming motors" in p.texts(mark)
        # A disarm while flying is refused unless forced.
        assert p.ack(ARM, 1).result == MAV.MAV_RESULT_ACCEPTED
        p.thrust = 0.8
        p.run_until(lambda q: not sim.plant.on_ground and q.t_s > t_armed + 15.0, 600)
        p.run_for(0.5)
        assert p.ack(ARM, 0).result == MAV.MAV_RESULT_FAILED
        assert sim.fcu.armed
        assert p.ack(ARM, 0, 21196).result == MAV.MAV_RESULT_ACCEPTED
        assert not sim.fcu.armed
