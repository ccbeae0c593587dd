"""The fault campaign's pure parts: the simulator's truth recorder, the plan, the
excursion from the reference and the outcome rule."""

from __future__ import annotations

import numpy as np

from sav_offboard.experiments.campaigns import PlanOptions, get_campaign
from sav_offboard.experiments.faults import (
    FAULT_S,
    Outcome,
    classify,
    excursion_m,
    phases_of,
)
from sitl.truth import TruthRecorder


def fly(truth: TruthRecorder, descent_m_s: float) -> None:
    """Up to 1 m at 0.5 m/s, then down at ``descent_m_s`` to the floor, 250 Hz."""
    t, z = 0.0, 0.0
    while z > -1.0:
        truth.observe(t, (0.0, 0.0, z), (0.0, 0.0, -0.5))
        t, z = t + 0.004, z - 0.5 * 0.004
    while z < 0.0:
        truth.observe(t, (0.0, 0.0, z), (0.0, 0.0, descent_m_s))
        t, z = t + 0.004, min(z + descent_m_s * 0.004, 0.0)
    for _ in range(50):  # resting on the floor
        truth.observe(t, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        t += 0.004


def test_truth_records_the_touchdown_speed_and_the_height() -> None:
    soft, hard = TruthRecorder(), TruthRecorder()
    fly(soft, 0.3)
    fly(hard, 1.6)
    assert soft.summary()["touchdown_speeds_m_s"] == [0.3]
    assert hard.summary()["touchdown_speeds_m_s"] == [1.6]
    s = soft.summary()
    assert 0.99 < s["max_height_m"] <= 1.0 + 1e-6 and not s["in_air_at_end"]
    assert s["track"][0] == [0.0, 0.0, 0.0, 0.0] and 0.09 < s["track"][1][0] < 0.11


def test_plan_every_fault_in_every_phase_seeded() -> None:
    plan = get_campaign("faults").plan
    specs = plan(PlanOptions(trials=5, seed=3))
    assert len(specs) == sum(len(phases_of(f)) for f in FAULT_S) * 5
    assert specs == plan(PlanOptions(trials=5, seed=3))  # same seed, same trials
    other = plan(PlanOptions(trials=5, seed=4))
    assert [s.params["start_s"] for s in specs] != [s.params["start_s"] for s in other]
    for s in specs:
        phase_s = phases_of(s.params["fault"])[s.params["phase"]]
        assert abs(s.params["start_s"] - phase_s) <= 0.3 + 1e-9  # rounded to 1 ms
        if s.params["duration_s"] > 0:  # a fault of the world, not a signal
            assert f"{s.params['start_s']}" in (s.scenario_yaml or "")
        else:
            assert 0.0 <= s.params["delay_s"] <= 0.5
    assert len(plan(PlanOptions(trials=5, seed=3, quick=True))) == 3


def test_excursion_is_truth_against_the_reference_at_the_floor_at_most() -> None:
    def height(t_s: float) -> float:  # up from the floor, down, and the landing's
        return -min(t_s, 1.0) if t_s < 5.0 else min(-1.0 + (t_s - 5.0), 0.0)  # reference

    t = np.round(np.arange(0.0, 10.0, 0.01), 3)
    log = {"t_s": t, "ref_p_n_m": np.zeros_like(t), "ref_p_e_m": np.zeros_like(t),
           # the landing's reference goes on into the floor, to 0.2 m below it
           "ref_p_d_m": np.array([height(x) + (0.2 if x >= 6.0 else 0.0) for x in t])}
    track = [[ti, 0.0, 0.3 if 2.0 <= ti < 2.1 else 0.0, height(ti)]
             for ti in np.round(np.arange(0.0, 10.0, 0.1), 3)]
    assert abs(excursion_m(log, track) - 0.3) < 1e-9


def test_outcomes() -> None:
    ground = {"touchdown_speeds_m_s": [0.3], "max_height_m": 1.0, "max_distance_m": 1.0,
              "in_air_at_end": False}
    done = {"final_state": "DONE", "states": ["HOVER", "LAND", "DONE"], "failsafes": []}
    assert classify(done, ground, 0.1)[0] is Outcome.COMPLETED
    held = {**done, "failsafes": ["MOCAP_LOST"]}
    assert classify(held, ground, 0.1)[0] is Outcome.COMPLETED
    timed_out = {**done, "failsafes": ["MOCAP_LOST", "MOCAP_TIMEOUT"]}
    assert classify(timed_out, ground, 0.1)[0] is Outcome.DAEMON_LANDED
    fcu = {**done, "states": ["HOVER", "LAND", "FCU_LAND", "DONE"], "failsafes": ["X"]}
    assert classify(fcu, ground, 0.1)[0] is Outcome.FCU_LANDED
    aborted = {"final_state": "ABORTED", "states": ["HOVER", "ABORTED"], "failsafes": ["X"]}
    assert classify(aborted, ground, 0.1)[0] is Outcome.FCU_LANDED
    outcome, why = classify(done, {**ground, "touchdown_speeds_m_s": [1.4]}, 0.1)
    assert outcome is Outcome.UNSAFE and "1.40 m/s" in why
    assert classify(done, ground, 1.2)[0] is Outcome.UNSAFE
    assert classify(done, {**ground, "max_height_m": 3.5}, 0.1)[0] is Outcome.UNSAFE
    assert classify(aborted, {**ground, "in_air_at_end": True}, 0.1)[0] is Outcome.UNSAFE


def test_sitl_mocap_freezes_then_spoofs_as_its_windows_say() -> None:
    from sitl.mocap_model import MocapModel, MocapParams, MocapSpoof
    from sitl.plant import RigidBodyState

    params = MocapParams(rate_hz=10.0, latency_s=0.0, pos_noise_std_m=0.0,
                         att_noise_std_rad=0.0, freezes=((1.0, 2.0),),
                         spoofs=(MocapSpoof(3.0, 4.0, (0.5, 0.0, 0.0), (0.2, 0.0, 0.0)),))
    model = MocapModel(params, np.random.default_rng(1))
    got = {}
    for k in range(50):
        t = k * 0.1
        truth = RigidBodyState(np.array([0.0, 0.0, -t]), np.zeros(3),
                               np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3))
        for sample in model.update(t, truth):
            got[round(sample.t_sample_s, 1)] = sample.p_ned
    assert len(got) == 50  # a frozen mocap keeps sending, stamped afresh
    assert got[1.5][2] == got[1.0][2] == got[0.9][2] == -0.9  # the last pose before it
    assert abs(got[2.0][2] + 2.0) < 1e-9  # live again
    assert abs(got[3.5][0] - 0.6) < 1e-9  # 0.5 m jump + 0.2 m/s for 0.5 s
    assert got[4.0][0] == 0.0
