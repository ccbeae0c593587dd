"""``sav-offboard``: run the daemon, fly the built-in SITL, plot a flight log, replay
one offline, run an experiment campaign.

    sav-offboard [--config FILE] [--controller dompc|nmpc|pid] [--fast]   # on the vehicle
    sav-offboard --sitl [--scenario NAME] [--autopilot px4|ardupilot] [--fast] ...
    sav-offboard doctor [--config FILE] [--seconds S]                  # preflight
    sav-offboard plot LOG_DIR [-o OUT_DIR]
    sav-offboard replay LOG_DIR [--observer] [--controller ...] [--set KEY.PATH=VALUE]...
    sav-offboard experiment NAME [--trials N] [--seed S] [--jobs J] [--out DIR]
    sav-offboard keys generate FILE | keys provision --device URL [--key FILE]
    sav-offboard sysid LOG... [--overlay-out FILE] [--figure PNG] [--json FILE]

A thin dispatcher: the flight itself is ``sav_offboard.harness`` (with ``--sitl``) or
the daemon; plots are ``sav_offboard.logs.plot``; replays ``sav_offboard.replay``;
campaigns ``sav_offboard.experiments``; signing keys ``sav_offboard.keys``;
identification ``sav_offboard.sysid``.
Each command imports what it needs only when it runs, so ``--help``, ``plot`` and
``experiment`` do not import the solver stack.
"""

from __future__ import annotations

import argparse
import asyncio
import errno
import json
import logging
import math
import sys
import time
from pathlib import Path
from typing import Any

from sav_offboard import package_version
from sav_offboard.config import ConfigFileError
from sav_offboard.errors import ConfigError

DEFAULT_CONFIG_PATH = Path("/etc/sav-offboard/config.yaml")
EXIT_OK, EXIT_FAILED, EXIT_CONFIG, EXIT_UNREACHABLE, EXIT_DEVICE = 0, 1, 2, 3, 4
EXIT_FOUND_ARMED = 5

_EXIT_CODES = """\
exit status:
  0  the mission was flown to its end
  1  the flight did not complete (a failsafe landed it, interrupted, ...)
  2  config: the file is unreadable or wrong, a signing key file that cannot be used
     (missing, not 32 bytes, not mode 0600, not the daemon user's), a flight controller
     heard only with another signing key (or none), or one set up so that the daemon
     must not fly it (another autopilot, a parameter)
  3  flight controller unreachable: no heartbeat (fcu.heartbeat_wait_s), not ready, a
     TCP peer refusing, a port busy (another process bound it)
  4  a device missing: the FCU's serial device or the gripper's (gripper.port)
  5  the vehicle was armed when the daemon started (a restart in flight): it did not
     arm or fly, left the vehicle to the FCU (asked it to land if in offboard) until it
     disarmed; the systemd unit does not restart on 5
Each of 2, 3, 4 and 5 ends with one line on stderr naming the problem.
"""


class _DeviceMissing(Exception):
    """A device the config names does not exist (exit 4)."""

_USAGE = """\
sav-offboard [--config FILE] [--overlay FILE]... [--controller dompc|nmpc|pid] [--fast]
       sav-offboard --version
       sav-offboard --sitl [--scenario NAME] [--mission NAME] [--seed S]
                           [--autopilot px4|ardupilot] [--fast] [--set KEY.PATH=VALUE]...
       sav-offboard doctor [--config FILE] [--seconds S] [--params FILE]
       sav-offboard plot LOG [-o OUT_DIR]
       sav-offboard replay LOG [--observer] [--config FILE] [--controller ...] [--set ...]
       sav-offboard experiment NAME [--trials N] [--seed S] [--jobs J] [--out DIR] ...
       sav-offboard keys generate FILE | provision --device URL [--key FILE]
       sav-offboard sysid LOG... [--overlay-out FILE] [--figure PNG] [--json FILE]
"""

_COMMANDS = """\
commands:
  (none)       run the daemon: on the vehicle with --config, or with --sitl against the
               built-in simulator (started as `python -m sitl`, over UDP and a pty)
  doctor       preflight report: FCU, parameters, mocap, gripper, clock, solver,
               real-time setup, disk; one line per check, exit 0/1/2 by the worst
               (sav-offboard doctor --help)
  plot         plot a flight log (sav-offboard plot --help)
  replay       re-run the controller (and the observer) on a recorded flight offline,
               with other weights or covariances if asked (sav-offboard replay --help)
  experiment   fly a campaign of SITL trials in parallel and report it
               (sav-offboard experiment --help)
  sysid        identify the vehicle from flight logs (hover thrust, attitude time
               constants, drag, mocap latency) and write a config overlay
               (sav-offboard sysid --help)
  keys         MAVLink 2 signing: generate a key, provision it on the vehicle over a
               trusted link (sav-offboard keys --help)
"""


class _StatusLine:
    """A live one-line status on a terminal; plain lines elsewhere."""

    def __init__(self) -> None:
        self.tty = sys.stderr.isatty()
        self._last = 0.0

    def __call__(self, text: str) -> None:
        if self.tty:
            sys.stderr.write("\r\x1b[K" + text[:150])
            sys.stderr.flush()
        elif time.monotonic() - self._last >= 5.0:
            self._last = time.monotonic()
            sys.stderr.write(text + "\n")

    def end(self) -> None:
        if self.tty:
            sys.stderr.write("\n")


def _print_summary(summary: dict[str, Any]) -> None:
    def fmt(d: dict[str, float]) -> str:
        return " ".join(f"{k}={v:.3f}" for k, v in d.items() if isinstance(v, float))

    print(f"scenario {summary.get('scenario', '-')}, controller {summary['controller']}, "
          f"final state {summary['final_state']}, grasped {summary['grasped']}")  # fmt: skip
    print(f"  rmse_m    {fmt(summary['rmse_m'])}")
    print(f"  max_err_m {fmt(summary['max_err_m'])}")
    print(f"  solve_ms  {fmt(summary['solve_ms'])}")
    print(f"  jitter_ms {fmt(summary['loop_jitter_ms'])}, deadline misses "
          f"{summary['deadline_misses']}")  # fmt: skip
    sim_s, wall_s = summary["sim_s"], summary["wall_s"]
    speed = sim_s / wall_s if wall_s > 0 and math.isfinite(sim_s) else math.nan
    print(f"  sim {sim_s:.1f} s in {wall_s:.1f} s wall ({speed:.1f}x)")
    print(f"  failsafes {', '.join(summary['failsafes']) or 'none'}")
    refused = {name: counts.get("signature_rejected", 0)
               for name, counts in summary.get("link", {}).items()}
    if any(refused.values()):
        print("  refused for their signature "
              + ", ".join(f"{name} {n}" for name, n in refused.items()))
    landing = summary.get("landing")
    if landing is not None:
        speed_m_s = landing["touchdown_speed_m_s"]
        touch = "not seen" if speed_m_s is None else f"at {speed_m_s:.2f} m/s"
        d, f = landing["disarm"], landing["force_disarm"]
        print(f"  touchdown {touch}; disarm asked {d['sent']}, refused {d['refused']}, "
              f"unanswered {d['unanswered']}, forced {f['sent']}")
    if summary.get("log_dir"):
        print(f"  log {summary['log_dir']}")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="sav-offboard", usage=_USAGE, epilog=_COMMANDS + "\n" + _EXIT_CODES,
        description="Flight software for a Soft Aerial Vehicle: run the daemon, fly the\n"
                    "built-in SITL, plot a flight log, run an experiment campaign.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--version", action="version", version=f"%(prog)s {package_version()}")
    d = p.add_argument_group("the daemon")
    d.add_argument("--config", type=Path, default=None, metavar="FILE",
                   help=f"daemon config (default {DEFAULT_CONFIG_PATH}; not with --sitl)")
    d.add_argument("--overlay", type=Path, action="append", default=[], metavar="FILE",
                   help="a partial config laid over --config (or the SITL's), e.g. what "
                        "`sav-offboard sysid` writes; may be given more than once")
    d.add_argument("--controller", choices=("dompc", "nmpc", "pid"), default=None,
                   help="the controller (default: the config's)")
    speed = d.add_mutually_exclusive_group()
    speed.add_argument("--fast", dest="fast", action="store_true", default=False,
                       help="accelerated deterministic time: follow the FCU's time stamps "
                            "(a lock-step simulator: --sitl, or `sav-sitl --lockstep`)")
    speed.add_argument("--realtime", dest="fast", action="store_false",
                       help="real time (the default; QGroundControl on 14550 sees the flight)")
    d.add_argument("--summary-json", type=Path, default=None, metavar="FILE",
                   help="write the flight's summary here")
    d.add_argument("-v", "--verbose", action="count", default=0)
    s = p.add_argument_group("the built-in simulator")
    s.add_argument("--sitl", action="store_true", help="fly the built-in simulator")
    s.add_argument("--scenario", default="grasp-sphere", metavar="NAME",
                   help="SITL scenario: a shipped one's name or a file (default grasp-sphere)")
    s.add_argument("--mission", default=None, metavar="NAME",
                   help="fly this shipped scenario's mission (default: the scenario's own), "
                        "e.g. for a scenario file derived from it")
    s.add_argument("--seed", type=int, default=None, help="the simulator's seed")
    s.add_argument("--autopilot", choices=("px4", "ardupilot"), default="px4",
                   help="the SITL's flight controller: PX4 over UDP, or ArduCopter over TCP "
                        "with firmware_params/sav-ardupilot.parm")
    s.add_argument("--log-dir", type=Path, default=None, metavar="DIR",
                   help="flight logs here")
    s.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE",
                   help="override a config key, e.g. mission.hover.duration_s=600")
    return p  # fmt: skip


def _plot_main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="sav-offboard plot", description="plot a flight log")
    p.add_argument("log", type=Path, help="flight directory or its controller.csv")
    p.add_argument("-o", "--out", type=Path, default=None, help="output directory")
    args = p.parse_args(argv)
    from sav_offboard.logs.plot import plot_flight  # matplotlib only when plotting

    out = args.out or (args.log if args.log.is_dir() else args.log.parent)
    for path in plot_flight(args.log, out):
        print(path)
    return EXIT_OK


async def _fly(args: argparse.Namespace) -> dict[str, Any]:
    """The flight ``args`` ask for, to its end; the daemon's summary."""
    if args.sitl:
        from sav_offboard.harness.flight import SitlFlight, fly_sitl

        flight = SitlFlight(
            scenario=args.scenario, controller=args.controller, mission=args.mission,
            autopilot=args.autopilot, seed=args.seed, fast=args.fast, log_dir=args.log_dir,
            overlays=tuple(args.overlay), overrides=tuple(args.set),
        )  # fmt: skip
        status = _StatusLine()
        try:
            return await fly_sitl(flight, status)
        finally:
            status.end()
    from dataclasses import replace

    from sav_offboard.config import load_config
    from sav_offboard.config.control import ControllerKind
    from sav_offboard.daemon.driver import Daemon, DaemonOptions
    from sav_offboard.harness.flight import run_daemon

    config = load_config(args.config or DEFAULT_CONFIG_PATH, args.overlay)
    if not Path(config.gripper.port).exists():
        raise _DeviceMissing(f"gripper: no device {config.gripper.port} (gripper.port)")
    if args.controller is not None:
        control = replace(config.control, controller=ControllerKind(args.controller))
        config = replace(config, control=control)
    options = DaemonOptions(fast=args.fast, setup_timeout_s=config.fcu.heartbeat_wait_s)
    return await run_daemon(Daemon(config, options))


def _daemon_main(args: argparse.Namespace) -> int:
    logging.basicConfig(
        level=logging.WARNING - 10 * args.verbose,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    # with the daemon: only when flying
    from sav_offboard.links.fcu import FcuError, FcuSetupError
    from sav_offboard.links.mavlink import LinkError

    try:
        summary = asyncio.run(_fly(args))
    except (ConfigFileError, ConfigError) as exc:
        return _fail(EXIT_CONFIG, f"config: {exc}")
    except FcuSetupError as exc:
        return _fail(EXIT_CONFIG, f"flight controller: {exc}")
    except FcuError as exc:
        return _fail(EXIT_UNREACHABLE, f"flight controller: {exc}")
    except _DeviceMissing as exc:
        return _fail(EXIT_DEVICE, str(exc))
    except LinkError as exc:
        return _fail(_link_exit_code(exc), f"link: {exc}")
    except KeyboardInterrupt:
        return EXIT_FAILED
    _print_summary(summary)
    if args.summary_json is not None:
        args.summary_json.write_text(json.dumps(summary, indent=2) + "\n")
    if summary["final_state"] == "FOUND_ARMED":
        return _fail(EXIT_FOUND_ARMED, "the vehicle was armed at start: not armed or flown, "
                     "left to the flight controller until it disarmed")
    return EXIT_OK if summary["final_state"] == "DONE" else EXIT_FAILED


def _fail(code: int, line: str) -> int:
    """Report an expected failure in one line on stderr; returns its exit code."""
    print(f"sav-offboard: {line}", file=sys.stderr)
    return code


def _link_exit_code(exc: Exception) -> int:
    """A link that could not be opened: a device that does not exist is exit 4, anything
    else (a port busy, a peer refusing) exit 3."""
    cause = exc.__cause__
    missing = isinstance(cause, OSError) and cause.errno == errno.ENOENT
    return EXIT_DEVICE if missing else EXIT_UNREACHABLE


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``sav-offboard``; returns the exit code."""
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["doctor"]:
        from sav_offboard.doctor.cli import main as doctor_main

        return doctor_main(argv[1:])
    if argv[:1] == ["plot"]:
        return _plot_main(argv[1:])
    if argv[:1] == ["replay"]:
        from sav_offboard.replay.cli import main as replay_main

        return replay_main(argv[1:])
    if argv[:1] == ["sysid"]:
        from sav_offboard.sysid.cli import main as sysid_main

        return sysid_main(argv[1:])
    if argv[:1] == ["keys"]:
        from sav_offboard.keys.cli import main as keys_main

        return keys_main(argv[1:])
    if argv[:1] == ["experiment"]:
        from sav_offboard.experiments.cli import main as experiment_main

        return experiment_main(argv[1:])
    return _daemon_main(_parser().parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
