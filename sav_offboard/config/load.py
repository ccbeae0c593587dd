"""The daemon's YAML file in: ``load_config(path) -> DaemonConfig``.

The text is parsed with a safe loader that reads ``1e-3`` as a number (as YAML 1.2
does) and notes the line of every key, so each mistake is reported as
``<file>:<line>: <key.path>: <reason>``, all of them at once, in the order of the file
(a duplicated key is one of them). A mistake about a key that is not in the file
(``version`` missing, a rule between two keys one of which is absent) is reported at the
line of the nearest enclosing key that is. The packaged ``default_config.yaml`` flies the
SITL.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import replace
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from sav_offboard.config.daemon import DaemonConfig, read_config
from sav_offboard.config.validate import ConfigFileError, Problem, join, key_path
from sav_offboard.errors import ConfigError


class _Loader(yaml.SafeLoader):
    """SafeLoader that notes duplicate keys and reads 1e-3 as a number (YAML 1.2)."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self.first_lines: dict[int, int] = {}
        """id of the node of a repeated key -> line of the key's first use, 1-based."""


def _construct_mapping(loader: _Loader, node: yaml.MappingNode, deep: bool = False) -> Any:
    loader.flatten_mapping(node)  # resolve YAML merge keys (<<) first, as SafeLoader does
    seen: dict[Any, int] = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        try:
            first = seen.get(key)
        except TypeError:  # an unhashable key: construct_mapping says so
            continue
        if first is None:
            seen[key] = key_node.start_mark.line + 1
        else:
            loader.first_lines[id(key_node)] = first
    return loader.construct_mapping(node, deep=deep)


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def _note_lines(node: yaml.Node, path: str, loader: _Loader, lines: dict[str, int],
                duplicates: list[Problem], inside: frozenset[int] = frozenset()) -> None:
    """Note in ``lines`` the line (1-based) of each key path under ``node``, and each
    repeated key in ``duplicates``."""
    if id(node) in inside:  # an alias of an enclosing node: already noted
        return
    inside = inside | {id(node)}
    if isinstance(node, yaml.MappingNode):
        for key_node, value_node in node.value:
            sub = join(path, str(key_node.value))
            line = key_node.start_mark.line + 1
            if id(key_node) in loader.first_lines:
                first = loader.first_lines[id(key_node)]
                duplicates.append(Problem(
                    sub, f"duplicate key (first on line {first}, again on line {line})", line))
            lines.setdefault(sub, line)
            _note_lines(value_node, sub, loader, lines, duplicates, inside)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            sub = f"{path}[{i}]"
            lines.setdefault(sub, item.start_mark.line + 1)
            _note_lines(item, sub, loader, lines, duplicates, inside)


def _line_of(path: str, lines: dict[str, int]) -> int | None:
    """The line of key ``path``, or of the nearest enclosing key in the file."""
    while path and path not in lines:
        cut = max(path.rfind("."), path.rfind("["))
        path = path[:cut] if cut > 0 else ""
    return lines.get(path)


def _read_yaml(text: str) -> tuple[Any, dict[str, int], list[Problem]]:
    """The data in ``text``, the line of each key path, and the repeated keys."""
    loader = _Loader(text)
    try:
        node = loader.get_single_node()
        data = loader.construct_document(node) if node is not None else None
    finally:
        loader.dispose()
    lines: dict[str, int] = {"": node.start_mark.line + 1 if node is not None else 1}
    duplicates: list[Problem] = []
    if node is not None:
        _note_lines(node, "", loader, lines, duplicates)
    return data, lines, duplicates


def _read_source(text: str, source: str) -> tuple[Any, dict[str, int], list[Problem]]:
    """``_read_yaml`` with a YAML syntax error raised as a ConfigFileError of source."""
    try:
        return _read_yaml(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigFileError(source, [Problem("", f"not valid YAML: {problem}", line)]) from None


def _overlay(base: Any, over: Any, origins: dict[str, str], source: str, path: str) -> Any:
    """``over`` laid on ``base``: mappings merged key by key, anything else replaced;
    ``origins`` notes the source of every key path ``over`` sets."""
    if isinstance(base, dict) and isinstance(over, dict):
        merged = dict(base)
        for key, value in over.items():
            sub = join(path, str(key))
            merged[key] = _overlay(base.get(key), value, origins, source, sub)
        return merged
    if path:
        origins[path] = source
        if isinstance(over, dict | list):
            _note_all(over, path, origins, source)
    return over


def _note_all(data: Any, path: str, origins: dict[str, str], source: str) -> None:
    items = data.items() if isinstance(data, dict) else (
        (f"[{i}]", v) for i, v in enumerate(data))
    for key, value in items:
        sub = f"{path}{key}" if str(key).startswith("[") else join(path, str(key))
        origins[sub] = source
        if isinstance(value, dict | list):
            _note_all(value, sub, origins, source)


def _origin_of(path: str, origins: dict[str, str]) -> str | None:
    """The overlay that set key ``path`` or the nearest key enclosing it, if one did."""
    while path:
        if path in origins:
            return origins[path]
        cut = max(path.rfind("."), path.rfind("["))
        path = path[:cut] if cut > 0 else ""
    return None


def parse_yaml(text: str, source: str = "<config>",
               overlays: Sequence[tuple[str, str]] = ()) -> DaemonConfig:
    """Parse and validate YAML ``text``; ``source`` names it in errors. Each overlay,
    (text, source) in order, is laid over it key by key (a mapping merged, any other
    value replaced) before validation.

    Raises ConfigFileError listing every mistake, one ``<source>:<line>: <key.path>:
    <reason>`` per line, each in the file that set the key.
    """
    data, lines, problems = _read_source(text, source)
    origins: dict[str, str] = {}
    over_lines: dict[str, dict[str, int]] = {}
    for over_text, over_source in overlays:
        over, o_lines, o_problems = _read_source(over_text, over_source)
        problems += [replace(p, file=over_source) for p in o_problems]
        if not isinstance(over, dict):
            problems.append(Problem("", "an overlay must be a mapping of config keys",
                                    o_lines.get(""), over_source))
            continue
        data = _overlay(data, over, origins, over_source, "")
        over_lines[over_source] = o_lines
    errors: list[ConfigError] = []
    config = read_config(data, source, errors)
    for error in errors:
        path = key_path(error)
        origin = _origin_of(path, origins)
        if origin is None:
            problems.append(Problem.of(error, _line_of(path, lines)))
        else:
            problems.append(Problem.of(error, _line_of(path, over_lines[origin]), origin))
    if config is None or problems:
        # stable: the order found within a line; the base file's problems first
        problems.sort(key=lambda p: (p.file is not None, p.file or "", p.line or 0))
        raise ConfigFileError(source, problems)
    return config


def _read_text(p: Path) -> str:
    try:
        return p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigFileError(str(p), [Problem("(file)", f"cannot read: {exc}")]) from None


def load_config(path: str | Path, overlays: Sequence[str | Path] = ()) -> DaemonConfig:
    """Read and validate the daemon's YAML file at ``path``, with each overlay file (a
    partial config, e.g. what ``sav-offboard sysid`` writes) laid over it in order.

    Raises ConfigFileError (a ConfigError, a ValueError) listing every mistake with the
    file, line, key path and why; an unreadable file is reported the same way.
    """
    p = Path(path)
    over = [(_read_text(Path(o)), str(o)) for o in overlays]
    return parse_yaml(_read_text(p), str(p), over)


def default_config_text() -> str:
    """The packaged default (SITL) configuration, as text."""
    return resources.files("sav_offboard.config").joinpath("default_config.yaml").read_text("utf-8")


def load_default_config() -> DaemonConfig:
    """The packaged default configuration for the SITL, validated."""
    return parse_yaml(default_config_text(), "sav_offboard/config/default_config.yaml")
