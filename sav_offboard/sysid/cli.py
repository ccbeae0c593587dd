"""``sav-offboard sysid LOG... [--overlay-out FILE] [--figure FILE] [--json FILE]``.

Identifies the vehicle from one or more flight logs (flight directories of ours, or any
PX4 / ArduPilot tlog) and prints the table; writes the daemon's config overlay, the fit's
figure and the estimates as JSON when asked. Exit 0 when every value the overlay
carries is pinned down, 1 when some are not (the overlay then holds only the others),
2 when the logs cannot be read or hold too little flight.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def main(argv: list[str]) -> int:
    """Entry point of ``sav-offboard sysid``; returns the exit code."""
    p = argparse.ArgumentParser(
        prog="sav-offboard sysid",
        description="Identify the vehicle from flight logs: hover thrust (and its change "
                    "with the battery's voltage), roll and pitch time constants, linear "
                    "drag per axis, mocap latency; with 95 %% intervals.")
    p.add_argument("logs", nargs="+", type=Path, metavar="LOG",
                   help="a flight directory (controller.csv + mavlink.tlog) or a .tlog")
    p.add_argument("--config", type=Path, default=None, metavar="FILE",
                   help="the daemon config flown (for the vehicle's mass; default: the "
                        "packaged default's)")
    p.add_argument("--overlay-out", type=Path, default=None, metavar="FILE",
                   help="write the config overlay of the pinned-down values here")
    p.add_argument("--figure", type=Path, default=None, metavar="PNG",
                   help="write the goodness-of-fit figure here")
    p.add_argument("--json", type=Path, default=None, metavar="FILE",
                   help="write the estimates as JSON here")
    args = p.parse_args(argv)

    from sav_offboard.config import ConfigFileError, load_config, load_default_config
    from sav_offboard.sysid.fits import FitError
    from sav_offboard.sysid.identify import identify
    from sav_offboard.sysid.report import figure, overlay_yaml, rows, table
    from sav_offboard.sysid.series import SeriesError, load_series

    try:
        config = load_config(args.config) if args.config else load_default_config()
        series = [load_series(path) for path in args.logs]
        ident = identify(series)
    except (ConfigFileError, SeriesError, FitError) as exc:
        print(f"sav-offboard sysid: {exc}", file=sys.stderr)
        return 2
    mass_kg = config.control.core.vehicle.mass_kg
    print(table(ident))
    if args.overlay_out is not None:
        args.overlay_out.write_text(overlay_yaml(ident, mass_kg), encoding="utf-8")
        print(f"overlay: {args.overlay_out}")
    if args.figure is not None:
        print(f"figure: {figure(ident, series, args.figure)}")
    if args.json is not None:
        args.json.write_text(json.dumps(ident.as_dict(), indent=2) + "\n", encoding="utf-8")
    return 0 if all(r.pinned for r in rows(ident) if r.in_overlay) else 1
