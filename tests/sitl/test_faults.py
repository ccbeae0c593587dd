"""The vehicle's faults by sim time (sitl/faults.py): the FCU link's loss, corruption and
cut, seeded; the battery's drop; the scenario's ``faults`` section."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sitl.battery import BatteryModel, BatteryParams
from sitl.faults import FaultParams, LinkFault, LinkFaults, gripper_silent
from sitl.scenario import ScenarioError, load_scenario


def draws(faults: LinkFaults, t0_s: float, t1_s: float) -> tuple[int, int, int]:
    """Messages at 100 Hz from t0 to t1: (lost inbound, lost outbound, corrupted outbound)."""
    data = bytes(range(40))
    lost_in = lost_out = corrupted = 0
    for k in range(round((t1_s - t0_s) * 100)):
        t = t0_s + k * 0.01
        lost_in += faults.lose_inbound(t)
        out = faults.outbound(t, data)
        lost_out += out is None
        corrupted += out is not None and out != data
    return lost_in, lost_out, corrupted


def test_link_loss_takes_its_share_inside_its_window_only() -> None:
    p = FaultParams(link_loss=(LinkFault((1.0, 11.0), 0.3),))
    f = LinkFaults(p, np.random.default_rng(1))
    assert draws(f, 0.0, 1.0) == (0, 0, 0)
    lost_in, lost_out, corrupted = draws(f, 1.0, 11.0)
    assert 250 < lost_in < 350 and 250 < lost_out < 350 and corrupted == 0
    assert draws(f, 11.0, 12.0) == (0, 0, 0)
    again = LinkFaults(p, np.random.default_rng(1))
    draws(again, 0.0, 1.0)
    assert draws(again, 1.0, 11.0) == (lost_in, lost_out, corrupted)  # seeded


def test_a_cut_loses_everything_and_corruption_garbles_bytes() -> None:
    f = LinkFaults(FaultParams(link_cut=((1.0, 2.0),)), np.random.default_rng(1))
    assert draws(f, 1.0, 2.0) == (100, 100, 0)
    c = LinkFaults(FaultParams(link_corrupt=(LinkFault((0.0, 10.0), 0.1),)),
                   np.random.default_rng(2))
    lost_in, lost_out, corrupted = draws(c, 0.0, 10.0)
    # garbled towards the FCU is a frame its CRC refuses: lost to it
    assert lost_out == 0 and 60 < corrupted < 140 and 60 < lost_in < 140
    assert not LinkFaults(FaultParams(), np.random.default_rng(1)).active


def test_battery_drop_sets_the_charge_and_the_voltage_follows() -> None:
    b = BatteryModel(BatteryParams(idle_current_a=0.0))
    v_full = b.voltage_v
    b.set_remaining(0.06)
    assert b.state.remaining == 0.06 and b.voltage_v < v_full - 2.0


def test_scenario_faults_section(tmp_path: Path) -> None:
    path = tmp_path / "s.yaml"
    path.write_text("version: 1\nextends: hover\nfaults:\n"
                    "  fcu_link: {loss: [{window: [1, 2], share: 0.1}], cut: [[3, 4]]}\n"
                    "  gripper: {unplugged_s: 5, silent: [[6, 7]]}\n"
                    "  battery: {drops: [{at_s: 8, remaining: 0.06}]}\n")
    f = load_scenario(path).faults
    assert f.link_loss == (LinkFault((1.0, 2.0), 0.1),) and f.link_cut == ((3.0, 4.0),)
    assert f.gripper_unplugged_s == 5.0 and gripper_silent(f, 6.5) and not gripper_silent(f, 7)
    assert f.battery_drops[0].remaining == 0.06
    assert load_scenario("hover").faults == FaultParams()
    path.write_text("version: 1\nextends: hover\nfaults:\n  fcu_link: {los: []}\n")
    with pytest.raises(ScenarioError, match=r"faults\.fcu_link\.los"):
        load_scenario(path)
    path.write_text("version: 1\nextends: hover\nfaults:\n"
                    "  fcu_link: {loss: [{window: [1, 2], share: 1.5}]}\n")
    with pytest.raises(ScenarioError, match=r"faults\.fcu_link\.loss"):
        load_scenario(path)


def test_a_battery_drop_at_once_or_run_down_linearly() -> None:
    from sitl.faults import BatteryDrop

    step, ramp = BatteryDrop(2.0, 0.06), BatteryDrop(2.0, 0.06, over_s=5.0)
    assert step.charge_at(1.9, 0.9) is None and step.charge_at(2.0, 0.9) == 0.06
    assert ramp.charge_at(2.0, 0.96) == 0.96
    assert abs(ramp.charge_at(4.5, 0.96) - 0.51) < 1e-12  # type: ignore[operator]
    assert ramp.charge_at(7.0, 0.96) == 0.06
    with pytest.raises(ValueError, match="over_s"):
        BatteryDrop(2.0, 0.06, over_s=-1.0)
