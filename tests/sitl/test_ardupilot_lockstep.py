"""Lock-step with the ArduCopter personality is deterministic: the same seed and the same
client give the same bytes on the wire, a TCP stream's chunking notwithstanding."""

from __future__ import annotations

from tests.sitl.helpers import GUIDED_NOGPS, MAV, ApPilot, running_ap_sim


def _scripted_flight(seed: int) -> list[bytes]:
    with running_ap_sim(seed=seed) as (_sim, conn):
        p = ApPilot(conn)
        p.wait_ready()
        p.set_param("ARMING_CHECK", 0)
        p.set_param("GUID_OPTIONS", 8)
        p.interval(105, 50.0)  # HIGHRES_IMU
        p.interval(33, 25.0)  # GLOBAL_POSITION_INT
        p.set_mode(GUIDED_NOGPS)
        p.run_until(lambda q: q.t_s >= 6.1, 600)
        assert p.ack(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == MAV.MAV_RESULT_ACCEPTED
        p.thrust = 0.55
        p.run_for(4.0)
        return [bytes(m.get_msgbuf()) for m in p.log]


def test_two_seeded_lockstep_runs_are_identical() -> None:
    a = _scripted_flight(21)
    b = _scripted_flight(21)
    assert len(a) > 1000
    assert a == b
    assert _scripted_flight(22) != a
