"""The shipped scenarios' missions, and the daemon's configuration for a simulated flight.

``missions.yaml`` (beside this module) holds, for each shipped simulator scenario, the
overlay on the daemon's packaged config that flies its mission: what an operator would
configure for that world. It is the one source of those missions; the simulator's
scenario files describe the world only. ``sitl_config`` lays an overlay and the
simulator's wiring (ports, gripper pty, log directory) over the packaged config;
``apply_overrides`` adds ``--set KEY.PATH=VALUE`` items.

Plain data in, plain data out: no daemon, solver or MAVLink import, so a campaign plan
or a test reads the missions without the flight stack.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from sav_offboard.config import default_config_text
from sav_offboard.errors import ConfigError

MISSIONS_RESOURCE = "missions.yaml"
"""The overlays' file, a package resource of ``sav_offboard.harness``."""


def deep_merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """``over`` laid on ``base``: mappings merge key by key, anything else replaces.

    Neither argument is changed; values of ``over`` that replace are shared, not copied."""
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def mission_overlays() -> dict[str, dict[str, Any]]:
    """The mission overlay of each shipped SITL scenario, by scenario name: a config
    fragment (``control``, ``mission`` sections) for the daemon's packaged config.
    Read afresh on each call: the caller may change what it gets."""
    text = resources.files("sav_offboard.harness").joinpath(MISSIONS_RESOURCE).read_text("utf-8")
    data: dict[str, dict[str, Any]] = yaml.safe_load(text)
    data.pop("version", None)
    return data


def sitl_config(
    scenario: str,
    controller: str | None,
    workdir: Path,
    ports: Mapping[str, int],
    mission: str | None = None,
    autopilot: str = "px4",
) -> dict[str, Any]:
    """The daemon's configuration (as a dict, for ``parse_config``) for flying the SITL in
    ``scenario``: a shipped scenario's name or a scenario file's path.

    ``mission`` names the shipped scenario whose mission overlay to fly (default: the
    scenario's own name); a scenario file of its own (a perturbed copy of a shipped one,
    say) flies the mission of the scenario it was made from this way. ``controller``
    (dompc | nmpc | pid) replaces the packaged one unless None. ``ports`` are UDP/TCP
    ports on 127.0.0.1: ``onboard`` (the daemon's FCU port, PX4), ``tcp`` (the
    simulator's FCU port, ArduPilot), ``mocap``. The gripper pty and the logs live in
    ``workdir``. ConfigError for an unknown mission or scenario.
    """
    data = yaml.safe_load(default_config_text())
    overlays = mission_overlays()
    known = ", ".join(sorted(overlays))
    if mission is not None:
        if mission not in overlays:
            raise ConfigError("--mission", f"unknown mission {mission!r} (known: {known})")
        data = deep_merge(data, overlays[mission])
    elif scenario in overlays:
        data = deep_merge(data, overlays[scenario])
    if scenario not in overlays and not Path(scenario).is_file():
        raise ConfigError("--scenario", f"unknown scenario {scenario!r} (known: {known})")
    # PX4 SITL sends its onboard link to us over UDP; ArduPilot SITL serves TCP
    fcu_url = (
        f"tcp:127.0.0.1:{ports['tcp']}"
        if autopilot == "ardupilot"
        else f"udpin:127.0.0.1:{ports['onboard']}"
    )
    wiring: dict[str, Any] = {
        "fcu": {"url": fcu_url, "autopilot": autopilot},
        "mocap": {"url": f"udpin:127.0.0.1:{ports['mocap']}"},
        "gripper": {"port": str(workdir / "gripper")},
        "log": {"dir": str(workdir / "logs")},
    }
    if controller is not None:
        wiring["control"] = {"controller": controller}
    return deep_merge(data, wiring)


def read_overlay(path: Path | str) -> dict[str, Any]:
    """A config overlay file's mapping; ConfigError naming the file if it is unreadable,
    not YAML or not a mapping."""
    try:
        data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ConfigError("--overlay", f"{path}: cannot read: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError("--overlay", f"{path}: an overlay must be a mapping of config keys")
    return data


def apply_overrides(data: dict[str, Any], overrides: Iterable[str]) -> dict[str, Any]:
    """``KEY.PATH=VALUE`` settings (VALUE read as YAML) on top of a config dict, which is
    changed in place and returned. ConfigError for an item without ``=`` or a path
    through a value that is not a section."""
    for item in overrides:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise ConfigError("--set", f"{item!r}: expected KEY.PATH=VALUE")
        node = data
        parts = key.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError("--set", f"{key}: {part} is not a section")
        node[parts[-1]] = yaml.safe_load(raw)
    return data
