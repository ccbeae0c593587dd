"""``sav-offboard sysid`` recovers the simulator's truth within 10 % on three worlds:
circle-257g, a slower attitude loop, a draggy airframe (``bench/sysid_worlds.py`` says
what each truth is and how it is known)."""

from __future__ import annotations

from pathlib import Path

import pytest

from bench.sysid_worlds import WORLDS, run_world
from sav_offboard.sysid.identify import identify
from sav_offboard.sysid.report import overlay
from sav_offboard.sysid.series import load_series

TOLERANCE = 0.10


@pytest.mark.integration
@pytest.mark.parametrize("world", list(WORLDS))
def test_sysid_recovers_the_simulators_truth(tmp_path: Path, world: str) -> None:
    row = run_world(world, tmp_path)
    checked = ["hover_thrust_norm", "tau_roll_s", "tau_pitch_s", "mocap_latency_s"]
    if world == "draggy":  # elsewhere the drag is small (0.18 N per m/s) beside the noise
        checked += ["drag_forward_per_s", "drag_right_per_s"]
    for key in checked:
        v = row["values"][key]
        assert abs(v["rel_error"]) <= TOLERANCE, (key, v)
    if world == "circle-257g":
        # a bare tlog (as any PX4 vehicle's, the autopilot's own estimate for position)
        # gives the hover thrust and the lags too; it has no mocap, so no latency
        ident = identify([load_series(Path(row["flight"]) / "mavlink.tlog")])
        assert ident.latency is None
        for key, est in (("hover_thrust_norm", ident.vertical.hover_thrust_norm),
                         ("tau_roll_s", ident.roll.tau_s), ("tau_pitch_s", ident.pitch.tau_s)):
            assert est.value == pytest.approx(row["values"][key]["truth"], rel=TOLERANCE), key
    if world == "draggy":
        # the overlay carries the drag as the daemon's model takes it: per unit of the
        # config's mass (1.002 kg, not the loaded 1.259 kg), the same acceleration
        ident = identify([load_series(Path(row["flight"]))])
        drag = overlay(ident, mass_kg=1.002)["control"]["vehicle"]["drag_frd_n_s_m"]
        truth = row["values"]["drag_forward_per_s"]["truth"]
        assert drag[0] / 1.002 == pytest.approx(truth, rel=TOLERANCE)
