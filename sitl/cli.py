"""``sav-sitl``: the built-in simulator as a PX4-like vehicle on UDP.

    sav-sitl [--scenario NAME|PATH] [--seed N] [--lockstep | --speed X] [--bind HOST]
             [--onboard-target HOST:PORT] [--gcs-target HOST:PORT]
             [--mocap-target HOST:PORT] [--gripper-link PATH] [--duration S] [-v]

It prints its ports and the gripper's serial port, then runs until Ctrl-C or the
duration (sim seconds).
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
from collections.abc import Sequence
from types import FrameType

from sitl.scenario import ScenarioError, load_scenario, scenario_names
from sitl.sim import SimConfig, SimError, Simulator, parse_hostport


def _hostport(text: str) -> tuple[str, int]:
    try:
        return parse_hostport(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface."""
    p = argparse.ArgumentParser(
        prog="sav-sitl",
        description="Soft Aerial Vehicle SITL: a PX4-like quadrotor on MAVLink/UDP.",
    )
    p.add_argument("--scenario", default="default",
                   help=f"scenario name ({', '.join(scenario_names())}) or YAML path")
    p.add_argument("--seed", type=int, default=None, help="override the scenario's seed")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--lockstep", action="store_true",
                      help="advance sim time only as setpoints arrive (deterministic)")
    mode.add_argument("--speed", type=float, default=1.0,
                      help="sim seconds per wall second (default 1: real time)")
    p.add_argument("--step", type=float, default=0.01,
                   help="lock-step control step, s (default 0.01)")
    p.add_argument("--bind", default="127.0.0.1", help="address to bind (default loopback)")
    p.add_argument("--onboard-port", type=int, default=14580)
    p.add_argument("--gcs-port", type=int, default=18570)
    p.add_argument("--mocap-port", type=int, default=0, help="mocap source port (0: any)")
    p.add_argument("--onboard-target", type=_hostport, default=("127.0.0.1", 14540))
    p.add_argument("--gcs-target", type=_hostport, default=("127.0.0.1", 14550))
    p.add_argument("--mocap-target", type=_hostport, default=("127.0.0.1", 14560))
    p.add_argument("--gripper-link", default=None, help="symlink to create to the gripper pty")
    p.add_argument("--no-gripper", action="store_true", help="no gripper serial port")
    p.add_argument("--duration", type=float, default=None, help="stop after S sim seconds")
    p.add_argument("-v", "--verbose", action="count", default=0,
                   help="log mode changes and status texts (-vv: debug)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``sav-sitl``; returns the exit code."""
    args = build_parser().parse_args(argv)
    level = logging.WARNING if args.verbose == 0 else (
        logging.INFO if args.verbose == 1 else logging.DEBUG)
    logging.basicConfig(level=level, format="%(asctime)s %(name)s %(message)s",
                        stream=sys.stderr)
    try:
        scenario = load_scenario(args.scenario)
        cfg = SimConfig(
            bind_host=args.bind, onboard_port=args.onboard_port, gcs_port=args.gcs_port,
            mocap_port=args.mocap_port, onboard_target=args.onboard_target,
            gcs_target=args.gcs_target, mocap_target=args.mocap_target,
            lockstep=args.lockstep, speed=args.speed, step_s=args.step,
            duration_s=args.duration, seed=args.seed, gripper=not args.no_gripper,
            gripper_link=args.gripper_link,
        )
        sim = Simulator(scenario, cfg)
    except (ScenarioError, SimError, ValueError) as e:
        print(f"sav-sitl: {e}", file=sys.stderr)
        return 2

    ports = sim.ports
    mode = "lock-step" if cfg.lockstep else f"{cfg.speed:g}x real time"
    print(f"sav-sitl: scenario {scenario.name} (seed {scenario.seed}), {mode}", flush=True)
    print(f"  onboard link  udp {cfg.bind_host}:{ports['onboard']} -> "
          f"{cfg.onboard_target[0]}:{cfg.onboard_target[1]}", flush=True)
    if cfg.gcs_target is not None:
        print(f"  gcs link      udp {cfg.bind_host}:{ports['gcs']} -> "
              f"{cfg.gcs_target[0]}:{cfg.gcs_target[1]}", flush=True)
    if cfg.mocap_target is not None:
        print(f"  mocap         udp {cfg.bind_host}:{ports['mocap']} -> "
              f"{cfg.mocap_target[0]}:{cfg.mocap_target[1]}", flush=True)
    if sim.gripper_path is not None:
        print(f"  gripper       {sim.gripper_path}", flush=True)

    def on_term(signum: int, frame: FrameType | None) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, on_term)
    try:
        sim.run()
    except KeyboardInterrupt:
        pass
    finally:
        sim.close()
    st = sim.stats
    print(f"sav-sitl: stopped at t={sim.t_s:.3f} s; {st.messages_out} messages out, "
          f"{st.messages_in} in, {st.datagrams_bad} bad datagrams", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
