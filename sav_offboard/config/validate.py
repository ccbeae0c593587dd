"""The one validator of the configuration: plain data in, frozen sections out, every
mistake reported.

Every section of the configuration is a frozen dataclass deriving from ``Section``, the
unit of each field in its docstring, and one code path validates them all:

- ``build(cls, raw, where, errors)`` converts a mapping of plain data (parsed YAML) by the
  field types (``coerce``; nested sections are built the same way) and constructs the
  section. Unknown keys, wrong types and failed checks are appended to ``errors`` (each a
  ConfigError naming ``where.key``) and building goes on, so a file with three mistakes
  reports three. A value of the wrong type is left at its default and a section whose
  checks fail is replaced by a valid stand-in, so the sections that depend on it are
  still checked.
- Construction (``__post_init__``, so ``dataclasses.replace`` too) runs the section's
  ``check(c)`` and raises ``ConfigErrors`` listing every check that failed.
- ``SetOnce``: a value the file sets in one place, copied into the sections that use it
  (the hover thrust, the control period); the same key in those sections is an error.
- ``ConfigErrors`` is one ConfigError listing several; ``ConfigFileError`` is the same in
  a file, one ``<file>:<line>: <key.path>: <reason>`` per line.

Numbers may be ints where the field is a float; bools only where it is a bool; lists (or
tuples) where it is a tuple.
"""

from __future__ import annotations

import contextlib
import dataclasses
import enum
import math
import types
import typing
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Self, TypeVar, Union

from sav_offboard.errors import ConfigError


class ConfigErrors(ConfigError):
    """Several ConfigErrors found together, one per line of the message.

    ``errors``: each of them; ``key``, ``reason`` and ``where`` are the first's.
    """

    def __init__(self, errors: Sequence[ConfigError]) -> None:
        flat = [one for error in errors for one in each_error(error)]
        first = flat[0]
        super().__init__(first.key, first.reason, first.where)
        self.errors = tuple(flat)
        self.args = ("\n".join(str(error) for error in self.errors),)

    def within(self, where: str) -> ConfigErrors:
        """The same errors with ``where`` prefixed to their locations."""
        return ConfigErrors([error.within(where) for error in self.errors])


def each_error(error: ConfigError) -> tuple[ConfigError, ...]:
    """The single errors in ``error`` (itself, or those of a ConfigErrors)."""
    return error.errors if isinstance(error, ConfigErrors) else (error,)


def key_path(error: ConfigError) -> str:
    """The dotted path of the key ``error`` is about (``mission.grasp.hold_s``)."""
    return ".".join(part for part in (error.where, error.key) if part)


@dataclass(frozen=True)
class Problem:
    """One mistake in a configuration file."""

    key_path: str
    """Dotted path of the key (``mission.grasp.hold_s``); empty for the file as a whole."""
    reason: str
    """Why it is wrong."""
    line: int | None = None
    """Line of the key in the file, 1-based (None: not known, the data was not read from
    a file)."""
    file: str | None = None
    """The file the key is in, when not the one the error is about (an overlay's)."""

    @classmethod
    def of(cls, error: ConfigError, line: int | None = None,
           file: str | None = None) -> Problem:
        """The problem ``error`` describes, found on ``line`` (of ``file``, if another)."""
        return cls(key_path(error) or "(top level)", error.reason, line, file)

    def message(self, file: str) -> str:
        """``<file>:<line>: <key.path>: <reason>`` (``<file>: ...`` without a line); the
        problem's own file, if it has one, instead of ``file``."""
        file = self.file or file
        at = file if self.line is None else f"{file}:{self.line}"
        return ": ".join(part for part in (at, self.key_path, self.reason) if part)


class ConfigFileError(ConfigError):
    """Every mistake in one configuration file, one per line of the message:
    ``<file>:<line>: <key.path>: <reason>``.

    ``file``: the file; ``problems``: each mistake, in the order of the file;
    ``key_path``, ``reason`` and ``line`` are the first's.
    """

    def __init__(self, file: str, problems: Sequence[Problem]) -> None:
        first = problems[0]
        where, _, key = first.key_path.rpartition(".")
        super().__init__(key, first.reason, where)
        self.file = file
        self.problems = tuple(problems)
        self.key_path = first.key_path
        self.line = first.line
        self.args = ("\n".join(problem.message(file) for problem in self.problems),)


@dataclass(frozen=True)
class SetOnce:
    """A value the file sets in one place, copied into every section that uses it."""

    value: Any
    """The value, as the field that receives it takes it."""
    set_at: str
    """Key path where the file sets it (``fcu.hover_thrust``)."""

    @property
    def reason(self) -> str:
        """Why setting it anywhere else is an error."""
        return f"set it once, as {self.set_at}"


def _not_finite(value: Any) -> str:
    values = value if isinstance(value, tuple) else (value,)
    bad = [v for v in values if isinstance(v, float) and not math.isfinite(v)]
    return f"; got {bad[0]!r}, not a finite number" if bad else ""


class Checks:
    """The failed checks of one section: ``Section.check`` reports them here, all of them."""

    def __init__(self, section: object) -> None:
        self._section = section
        self.errors: list[ConfigError] = []

    def that(self, ok: bool, key: str, reason: str) -> None:
        """Report ``key: reason`` unless ``ok``."""
        if not ok:
            self.fail(key, reason)

    def fail(self, key: str, reason: str) -> None:
        """Report ``key: reason`` (a non-finite value of the field is named in it)."""
        value = getattr(self._section, key, None)
        self.errors.append(ConfigError(key, reason + _not_finite(value)))

    def positive(self, *keys: str) -> None:
        """Each field named in ``keys`` is a finite number > 0."""
        for key in keys:
            v = getattr(self._section, key)
            self.that(math.isfinite(v) and v > 0, key, "must be > 0")

    def non_negative(self, *keys: str) -> None:
        """Each field named in ``keys`` is a finite number >= 0."""
        for key in keys:
            v = getattr(self._section, key)
            self.that(math.isfinite(v) and v >= 0, key, "must be >= 0")


class Section:
    """Base of every configuration section (each a frozen dataclass): validated when
    constructed, built from plain data by ``from_dict``, turned back by ``to_dict``."""

    __dataclass_fields__: ClassVar[dict[str, Any]]
    SECTION: ClassVar[str] = ""
    """The section's name: where ``from_dict`` locates its errors by default."""

    def __post_init__(self) -> None:
        checks = Checks(self)
        self.check(checks)
        if checks.errors:
            raise ConfigErrors(checks.errors)

    def check(self, c: Checks) -> None:
        """Report each value out of range (the section's own rules) to ``c``."""

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None, where: str = "") -> Self:
        """The section from a mapping of plain data; raise ConfigErrors naming
        ``where.key`` for every unknown key, wrong type and failed check."""
        errors: list[ConfigError] = []
        section = build(cls, d, where or cls.SECTION, errors)
        if errors:
            raise ConfigErrors(errors)
        return section

    def to_dict(self) -> dict[str, Any]:
        """Plain data (lists for tuples, values for enums, strings for paths, dicts for
        sections) that ``from_dict`` reads back."""
        return {f.name: _plain(getattr(self, f.name)) for f in dataclasses.fields(self)}


def _plain(value: Any) -> Any:
    if isinstance(value, Section):
        return value.to_dict()
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    if isinstance(value, enum.Enum):
        return value.value
    if isinstance(value, Path):
        return str(value)
    return value


S = TypeVar("S", bound=Section)


def field_types(cls: type[Section]) -> dict[str, Any]:
    """The type of each field of section ``cls`` that the constructor takes, in order."""
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls) if f.init}


def _is_section(tp: Any) -> bool:
    return isinstance(tp, type) and issubclass(tp, Section)


def join(where: str, key: str) -> str:
    """The key path of ``key`` inside ``where``."""
    return f"{where}.{key}" if where else key


def as_mapping(raw: Any, where: str, errors: list[ConfigError]) -> Mapping[str, Any]:
    """``raw`` as the mapping of a section (None: empty); anything else is an error."""
    if raw is None:
        return {}
    if not isinstance(raw, Mapping):
        errors.append(ConfigError("", f"expected a mapping of keys, got {raw!r}", where))
        return {}
    return raw


def build(
    cls: type[S],
    raw: Any,
    where: str,
    errors: list[ConfigError],
    *,
    given: Mapping[str, Any] | None = None,
    copied: Mapping[str, SetOnce] | None = None,
    skip: Collection[str] = (),
) -> S:
    """Section ``cls`` from the mapping ``raw`` found at key path ``where``.

    Every mistake is appended to ``errors``: a value of the wrong type is left at its
    default, and a section whose checks fail is replaced by a valid stand-in (what was
    given and copied, defaults for the rest).

    ``given``: fields that are not keys here (the caller built them); ``copied``: fields
    set elsewhere in the file, whose keys here are errors (dotted for a nested section:
    ``failsafe.mocap_stale_s``); ``skip``: keys of ``raw`` the caller reads itself.
    """
    data = as_mapping(raw, where, errors)
    own: dict[str, SetOnce] = {}
    nested: dict[str, dict[str, SetOnce]] = {}
    for path, once in (copied or {}).items():
        head, dot, rest = path.partition(".")
        if dot:
            nested.setdefault(head, {})[rest] = once
        else:
            own[head] = once
    fixed = {**(given or {}), **{name: once.value for name, once in own.items()}}
    hints = field_types(cls)
    keys = [name for name in hints if name not in fixed]
    kwargs = dict(fixed)
    for key, value in data.items():
        if key in skip:
            continue
        if key in own:
            errors.append(ConfigError(key, own[key].reason, where))
        elif not isinstance(key, str) or key not in keys:
            known = ", ".join([*keys, *skip])
            errors.append(ConfigError(str(key), f"unknown key (known: {known})", where))
        elif _is_section(hints[key]):
            kwargs[key] = build(hints[key], value, join(where, key), errors,
                                copied=nested.get(key))
        else:
            try:
                kwargs[key] = coerce(key, hints[key], value)
            except ConfigError as exc:
                errors.append(exc.within(where) if where else exc)
    for name, once_inside in nested.items():
        if name not in kwargs:
            kwargs[name] = build(hints[name], None, join(where, name), errors,
                                 copied=once_inside)
    try:
        return cls(**kwargs)
    except ConfigError as exc:
        errors.extend(e.within(where) if where else e for e in each_error(exc))
    try:  # the stand-in: what the caller fixed, defaults for the rest
        return cls(**fixed)
    except ConfigError:
        return cls()


_TYPE_WORDS = {float: "a number", int: "an integer", str: "a string", bool: "true/false",
               Path: "a path", type(None): "null"}


def _describe(tp: Any) -> str:
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        return "one of " + ", ".join(str(m.value) for m in tp)
    if typing.get_origin(tp) is tuple:
        args = typing.get_args(tp)
        return "a list of numbers" if args[-1:] == (Ellipsis,) else f"a list of {len(args)} numbers"
    return _TYPE_WORDS.get(tp, getattr(tp, "__name__", str(tp)))


def coerce(key: str, tp: Any, raw: Any) -> Any:
    """The plain value ``raw`` as field type ``tp``, or raise ConfigError naming ``key``.

    Finite ranges are the sections' checks, not this: a float may be nan or inf here.
    """
    origin = typing.get_origin(tp)
    if origin in (Union, types.UnionType):
        options = typing.get_args(tp)
        if raw is None and type(None) in options:
            return None
        real = [o for o in options if o is not type(None)]
        if len(real) == 1:  # "X | None": X's own, more precise, message
            return coerce(key, real[0], raw)
        for option in real:
            with contextlib.suppress(ConfigError):
                return coerce(key, option, raw)
        wanted = " or ".join(_describe(o) for o in options)
        raise ConfigError(key, f"expected {wanted}, got {raw!r}")
    if origin is tuple:
        if not isinstance(raw, list | tuple):
            raise ConfigError(key, f"expected {_describe(tp)}, got {raw!r}")
        args = typing.get_args(tp)
        items = [args[0]] * len(raw) if args[-1:] == (Ellipsis,) else list(args)
        if len(raw) != len(items):
            raise ConfigError(key, f"expected {len(items)} numbers, got {len(raw)}")
        return tuple(coerce(f"{key}[{i}]", item, value)
                     for i, (item, value) in enumerate(zip(items, raw, strict=True)))
    if tp is bool:
        if not isinstance(raw, bool):
            raise ConfigError(key, f"expected true/false, got {raw!r}")
        return raw
    if tp is int:
        if isinstance(raw, bool) or not isinstance(raw, int):
            raise ConfigError(key, f"expected an integer, got {raw!r}")
        return raw
    if tp is float:
        if isinstance(raw, bool) or not isinstance(raw, int | float):
            raise ConfigError(key, f"expected a number, got {raw!r}")
        return float(raw)
    if tp is str:
        if not isinstance(raw, str):
            raise ConfigError(key, f"expected a string, got {raw!r}")
        return raw
    if tp is Path:
        if not isinstance(raw, str | Path) or not str(raw):
            raise ConfigError(key, f"expected a path, got {raw!r}")
        return Path(raw)
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        for member in tp:
            if raw is member or raw == member.value:
                return member
        raise ConfigError(key, f"expected {_describe(tp)}, got {raw!r}")
    raise ConfigError(key, f"unsupported field type {tp!r}")
