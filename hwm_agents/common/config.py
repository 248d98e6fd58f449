"""Config dataclasses from YAML with `key=value` overrides, validated field by field.

Every agent's hyperparameters are a frozen dataclass. `from_dict` refuses an unknown key (with
the closest known names) and a value of the wrong type, naming the key, so a typo in a sweep
config fails at launch instead of silently training with the default.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
import types
import typing
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml

C = TypeVar("C")


class ConfigError(ValueError):
    """A config key that does not exist or a value that does not fit its field."""


def _coerce(key: str, value: Any, annotation: Any) -> Any:
    """`value` checked (and int→float widened) against the field's type annotation."""
    origin = typing.get_origin(annotation)
    if origin is typing.Union or origin is types.UnionType:
        options = typing.get_args(annotation)
        if value is None and type(None) in options:
            return None
        for option in options:
            if option is type(None):
                continue
            try:
                return _coerce(key, value, option)
            except ConfigError:
                continue
        raise ConfigError(f"config key {key!r}: {value!r} is not {annotation}")
    if origin is typing.Literal:
        if value not in typing.get_args(annotation):
            raise ConfigError(
                f"config key {key!r}: {value!r} is not one of {typing.get_args(annotation)}"
            )
        return value
    if origin is dict:
        if not isinstance(value, Mapping):
            raise ConfigError(f"config key {key!r}: expected a mapping, got {value!r}")
        key_type, value_type = typing.get_args(annotation) or (str, Any)
        return {
            _coerce(key, k, key_type): _coerce(f"{key}.{k}", v, value_type)
            for k, v in value.items()
        }
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"config key {key!r}: expected a list, got {value!r}")
        args = typing.get_args(annotation)
        inner = args[0] if args else Any
        return tuple(_coerce(key, item, inner) for item in value)
    if annotation is Any:
        return value
    if annotation is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"config key {key!r}: expected a number, got {value!r}")
        return float(value)
    if annotation is int:
        if isinstance(value, bool) or not isinstance(value, int):
            whole = isinstance(value, float) and value.is_integer()  # 1e5 reads as 100000.0
            hint = f" (write {int(value)})" if whole else ""
            raise ConfigError(f"config key {key!r}: expected an integer, got {value!r}{hint}")
        return value
    if annotation is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"config key {key!r}: expected true/false, got {value!r}")
        return value
    if annotation is str:
        if not isinstance(value, str):
            raise ConfigError(f"config key {key!r}: expected a string, got {value!r}")
        return value
    raise ConfigError(f"config key {key!r}: unsupported field type {annotation}")


def check_numbers(
    config: Any, positive: Iterable[str] = (), nonnegative: Iterable[str] = ()
) -> None:
    """Raise unless each `positive` field of `config` is a finite number > 0 and each
    `nonnegative` one a finite number >= 0 (a config's __post_init__ calls it)."""
    for keys, low, bound in ((positive, 0.0, "> 0"), (nonnegative, None, ">= 0")):
        for key in keys:
            value = getattr(config, key)
            if not (math.isfinite(value) and (value > 0 if low is not None else value >= 0)):
                raise ValueError(f"{key} must be a finite number {bound}, got {value}")


def from_dict(cls: type[C], values: Mapping[str, Any], *, where: str = "") -> C:
    """Build dataclass `cls` from `values`, refusing unknown keys and ill-typed values."""
    hints = typing.get_type_hints(cls)
    fields = {f.name for f in dataclasses.fields(cls) if f.init}  # type: ignore[arg-type]
    kwargs = {}
    for key, value in values.items():
        if key not in fields:
            close = difflib.get_close_matches(key, sorted(fields), n=3)
            hint = f" (did you mean {', '.join(close)}?)" if close else ""
            origin = f" in {where}" if where else ""
            raise ConfigError(f"unknown config key {key!r}{origin} for {cls.__name__}{hint}")
        kwargs[key] = _coerce(key, value, hints[key])
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{cls.__name__}: {err}") from None


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader, reading `3e-4` and `1e5` as numbers as YAML 1.2 and Python do
    (YAML 1.1 wants a dot and a signed exponent, `3.0e-4`, and makes `3e-4` a string)."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def _load_yaml_text(text: str, where: str) -> Any:
    """`text` parsed as YAML; a syntax error is a one-line ConfigError naming `where`."""
    try:
        return yaml.load(text, Loader=_Loader)  # a SafeLoader: builds plain data only
    except yaml.YAMLError as err:
        if isinstance(err, yaml.MarkedYAMLError) and err.problem_mark is not None:
            mark = err.problem_mark
            problem = ": ".join(p for p in (err.context, err.problem) if p)
            detail = f"{problem} (line {mark.line + 1}, column {mark.column + 1})"
        else:
            detail = " ".join(str(err).split())
        raise ConfigError(f"{where} is not valid YAML: {detail}") from None


def parse_overrides(overrides: Iterable[str]) -> dict[str, Any]:
    """`["lr=3e-4", "mpc=false"]` → `{"lr": 3e-4, "mpc": False}` (values parsed as YAML)."""
    parsed: dict[str, Any] = {}
    for item in overrides:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"override {item!r} is not key=value")
        value = _load_yaml_text(text, f"override {item!r}: its value") if text.strip() else ""
        parsed[key.strip()] = value
    return parsed


def load_yaml(path: str | Path) -> dict[str, Any]:
    """The mapping of config keys in YAML file `path`."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"config file {path} does not exist")
    data = _load_yaml_text(path.read_text(), f"config file {path}") or {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path} must hold a mapping of config keys, not {type(data).__name__}")
    return data


def task_sections(
    path: str | Path, data: Mapping[str, Any], tasks: Iterable[str], other_keys: Iterable[str] = ()
) -> dict[str, dict[str, Any]]:
    """A per-task config file's sections (`default:` and one per task), checked: every key a
    section name (or one of `other_keys`, which the caller has taken out), every section a
    mapping. Merge them for a task with `for_task`."""
    tasks = tuple(tasks)
    unknown = set(data) - {"default", *tasks}
    if unknown:
        names = ", ".join(repr(k) for k in (*other_keys, "default"))
        raise ConfigError(
            f"{path}: unknown sections {sorted(unknown)}; use {names} or a task of {tasks}"
        )
    for key, section in data.items():
        if not isinstance(section or {}, dict):
            raise ConfigError(f"{path}: section {key!r} must be a mapping of config keys")
    return {key: dict(section or {}) for key, section in data.items()}


def for_task(sections: Mapping[str, Mapping[str, Any]], task: str) -> dict[str, Any]:
    """The `default:` section, then the task's on top."""
    return {**sections.get("default", {}), **sections.get(task, {})}


def load_config(
    cls: type[C],
    path: str | Path | None = None,
    overrides: Iterable[str] | Mapping[str, Any] = (),
    **values: Any,
) -> C:
    """`cls` from (in increasing precedence) the YAML file, keyword values and overrides."""
    merged: dict[str, Any] = {}
    if path is not None:
        merged.update(load_yaml(path))
    merged.update(values)
    merged.update(overrides if isinstance(overrides, Mapping) else parse_overrides(overrides))
    return from_dict(cls, merged, where=str(path) if path else "")


def to_dict(config: Any) -> dict[str, Any]:
    """A config as plain JSON/YAML types (tuples become lists)."""
    return {
        key: list(value) if isinstance(value, tuple) else value
        for key, value in dataclasses.asdict(config).items()
    }
