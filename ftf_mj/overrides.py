"""The one override engine: ``--set gains.k2=40`` (text) or a campaign's TOML values on a
frozen tree of dataclasses (``ftf_mj.config``), and its inverse, ``to_dict`` / ``from_dict``.

Keys are dotted field names with ``[i]`` indices into tuple fields; values are checked against
the fields' annotations (a table becomes the nested dataclass, recursively; unknown fields are
errors naming the key), then validated by the dataclasses themselves. The command line, the
campaigns and the envs all go through here, so they report the same error for the same bad
key or value. Re-exported by ``ftf_mj.config``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import types
import typing
from typing import Any

from ftf_mj.errors import ConfigError

_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_SEGMENT = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)")
_NONE = type(None)
_TRUE, _FALSE = ("1", "true", "yes", "on"), ("0", "false", "no", "off")


def parse_path(key: str) -> list[str | int]:
    """``"faults.faults[1].start"`` -> ["faults", "faults", 1, "start"]."""
    out: list[str | int] = []
    for part in key.split("."):
        m = _SEGMENT.fullmatch(part)
        if not m:
            raise ConfigError(f"cannot read key {key!r} at {part!r} (use dotted field names and "
                              f"[i] indices, e.g. faults.faults[0].start)")
        out.append(m.group(1))
        out.extend(int(i) for i in re.findall(r"\[(\d+)\]", m.group(2)))
    return out


def _hints(obj_or_cls: Any) -> dict[str, Any]:
    cls = obj_or_cls if isinstance(obj_or_cls, type) else type(obj_or_cls)
    return typing.get_type_hints(cls)


def _unknown(name: str, key: str, cls: type) -> ConfigError:
    fields = ", ".join(sorted(f.name for f in dataclasses.fields(cls)))
    return ConfigError(f"unknown override key {key!r}: {cls.__name__} has no field {name!r}; "
                       f"valid fields: {fields}")


def _describe(hint: Any, plural: bool = False) -> str:
    """``float`` -> "a number", ``tuple[float, ...]`` -> "a list of numbers", and so on."""
    names = {bool: ("a boolean (true/false)", "booleans"), int: ("an integer", "integers"),
             float: ("a number", "numbers"), str: ("a string", "strings")}
    if hint in names:
        return names[hint][plural]
    if dataclasses.is_dataclass(hint):
        return f"tables of {hint.__name__} fields" if plural else \
            f"a table of {hint.__name__} fields"
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is tuple and args:
        if len(args) == 2 and args[1] is Ellipsis:
            inner = f"a list of {_describe(args[0], True)}"
        elif len(set(args)) == 1:
            inner = f"a list of {len(args)} {_describe(args[0], True)}"
        else:
            inner = f"a list of {len(args)} entries"
        return ("lists" + inner[len("a list"):]) if plural else inner
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_describe(a, plural) for a in args if a is not _NONE)
    return "values" if plural else "a value"


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _check(value: Any, hint: Any, current: Any, key: str) -> Any:
    """``value`` (from TOML/JSON, or parsed text) as a value of a field annotated ``hint``.

    A table on a dataclass field updates the fields it names (``current`` holds the others);
    a table where a dataclass is expected and there is no current one builds it from its
    defaults (``from_dict``). Numbers: an integer is accepted where a float is expected, NaN
    and booleans are not.
    """
    cls = type(current) if dataclasses.is_dataclass(current) else (
        hint if dataclasses.is_dataclass(hint) else None)
    if cls is not None:
        if isinstance(value, cls):
            return value
        if not isinstance(value, dict) and dataclasses.is_dataclass(current):
            raise ConfigError(f"{key}: is a group ({cls.__name__}); give a table of its fields "
                              f"or set one of them "
                              f"({', '.join(f.name for f in dataclasses.fields(cls))}), "
                              f"got {value!r}")
        if dataclasses.is_dataclass(current):
            return set_fields(current, value, key + ".")
        return from_dict(cls, value, key)  # a table of cls fields, or a ConfigError saying so
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None and _NONE in args:
            return None
        options = [a for a in args if a is not _NONE]
        errors = []
        for option in options:
            try:
                return _check(value, option, current, key)
            except ConfigError as exc:
                errors.append(exc)
        if len(errors) == 1:
            raise errors[0]
        raise ConfigError(f"{key}: expected {_describe(hint)}, got {value!r}")
    if origin is tuple and args:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{key}: expected {_describe(hint)}, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            elems = [args[0]] * len(value)
        elif len(value) != len(args):
            raise ConfigError(f"{key}: expected {_describe(hint)}, got {len(value)} entries "
                              f"({value!r})")
        else:
            elems = list(args)
        return tuple(_check(v, h, None, f"{key}[{i}]")
                     for i, (v, h) in enumerate(zip(value, elems)))
    if hint is bool and not isinstance(value, bool):
        raise ConfigError(f"{key}: expected {_describe(bool)}, got {value!r}")
    if hint is int and (not isinstance(value, int) or isinstance(value, bool)):
        raise ConfigError(f"{key}: expected {_describe(int)}, got {value!r}")
    if hint is float:
        if not _is_number(value) or (isinstance(value, float) and math.isnan(value)):
            raise ConfigError(f"{key}: expected {_describe(float)}, got {value!r}")
        return float(value)
    if hint is str and not isinstance(value, str):
        raise ConfigError(f"{key}: expected {_describe(str)}, got {value!r}")
    return _tuplify(value)


def _coerce(value: str, target_type: Any, key: str) -> Any:
    """Command-line text for a field annotated ``target_type``: booleans, integers, numbers and
    strings as written, anything else (lists, tables) as JSON. Checked by ``_check`` after."""
    args = typing.get_args(target_type)
    if _NONE in args and value.lower() in ("none", "null"):
        return None
    options = [a for a in args if a is not _NONE] if args and typing.get_origin(target_type) in (
        typing.Union, types.UnionType) else [target_type]
    base = options[0] if len(options) == 1 else None
    if base is str:
        return value
    if base is bool:
        if value.lower() in _TRUE:
            return True
        if value.lower() in _FALSE:
            return False
        raise ConfigError(f"{key}: expected {_describe(bool)}, got {value!r}")
    if base in (int, float):
        try:
            return base(value)
        except ValueError:
            raise ConfigError(f"{key}: expected {_describe(base)}, got {value!r}") from None
    try:
        return _tuplify(json.loads(value))
    except json.JSONDecodeError:
        raise ConfigError(f"{key}: expected {_describe(target_type)} written as JSON, got "
                          f"{value!r}") from None


def _tuplify(value: Any) -> Any:
    if isinstance(value, list):
        return tuple(_tuplify(v) for v in value)
    return value


def _replace(obj: Any, changes: dict[str, Any], key: str) -> Any:
    """``dataclasses.replace`` with the dataclass's own validation errors as one line."""
    try:
        return dataclasses.replace(obj, **changes)
    except ConfigError:
        raise
    except (TypeError, ValueError, OverflowError) as exc:
        raise ConfigError(f"{key}: {exc}") from None


def _set_path(obj: Any, path: list[str | int], value: Any, key: str, hint: Any, text: bool
              ) -> Any:
    """``obj`` (annotated ``hint``) with ``path`` set to ``value``; ``key`` names it in errors."""
    if not path:
        if text and isinstance(value, str):
            value = _coerce(value, hint, key)
        return _check(value, hint, obj, key)
    head, rest = path[0], path[1:]
    if isinstance(head, int):
        if not isinstance(obj, tuple):
            raise ConfigError(f"{key}: [{head}] indexes a {type(obj).__name__}, not a list")
        if not 0 <= head < len(obj):
            raise ConfigError(f"{key}: index [{head}] is out of range (the list has {len(obj)} "
                              f"entries; set the whole list first)")
        args = typing.get_args(hint)
        elem = args[0] if len(args) == 2 and args[1] is Ellipsis else (
            args[head] if head < len(args) else Any)
        items = list(obj)
        items[head] = _set_path(items[head], rest, value, key, elem, text)
        return tuple(items)
    if not dataclasses.is_dataclass(obj):
        raise ConfigError(f"{key}: {type(obj).__name__} has no field {head!r}")
    if head not in {f.name for f in dataclasses.fields(obj)}:
        raise _unknown(head, key, type(obj))
    new = _set_path(getattr(obj, head), rest, value, key, _hints(obj)[head], text)
    return _replace(obj, {head: new}, key)


def override(obj: Any, key: str, value: Any, *, text: bool = True) -> Any:
    """Return a copy of the dataclass tree ``obj`` with ``key`` set to ``value``.

    ``key`` is a dotted path with ``[i]`` indices (``faults.faults[0].start``). With ``text``
    (the command line), a string ``value`` is read as the field's type (JSON for lists and
    tables); otherwise (TOML, JSON) values are taken as they are. Either way the value is
    checked against the field's annotation, a table becomes the nested dataclass, and unknown
    keys raise ``ConfigError`` naming the key and the valid fields.
    """
    return _set_path(obj, parse_path(key), value, key, type(obj), text)


def set_fields(obj: Any, values: dict, prefix: str = "", *, text: bool = False) -> Any:
    """``obj`` with the fields named in ``values`` set together (one validation, so that fields
    that depend on each other can change at once), nested tables updating nested fields;
    dotted or indexed names are set one by one after them. ``prefix`` names ``obj`` in errors.
    """
    if not isinstance(values, dict):
        raise ConfigError(f"{prefix.rstrip('.') or 'values'}: expected a table, got {values!r}")
    plain = {k: v for k, v in values.items() if _NAME.fullmatch(str(k))}
    if plain:
        if not dataclasses.is_dataclass(obj):
            raise ConfigError(f"{prefix.rstrip('.')}: {type(obj).__name__} has no fields")
        names = {f.name for f in dataclasses.fields(obj)}
        for name in plain:
            if name not in names:
                raise _unknown(name, f"{prefix}{name}", type(obj))
        hints = _hints(obj)
        new = {k: _set_path(getattr(obj, k), [], v, f"{prefix}{k}", hints[k], text)
               for k, v in plain.items()}
        obj = _replace(obj, new, prefix.rstrip(".") or type(obj).__name__)
    for name, value in values.items():
        if name not in plain:
            obj = _set_path(obj, parse_path(str(name)), value, f"{prefix}{name}", type(obj),
                            text)
    return obj


def apply_overrides(obj: Any, pairs: typing.Iterable[str]) -> Any:
    """Apply ``key=value`` strings in order (the CLI's ``--set``); ``pairs`` is a list of them
    (a lone string would be read character by character, so it is refused)."""
    if isinstance(pairs, (str, bytes)) or not isinstance(pairs, typing.Iterable):
        raise ConfigError(f"overrides must be a list of 'key=value' strings, got {pairs!r}"
                          + (f"; write [{pairs!r}]" if isinstance(pairs, str) else ""))
    for pair in pairs:
        if not isinstance(pair, str):
            raise ConfigError(f"overrides must be 'key=value' strings, got {pair!r}")
        key, sep, value = pair.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set expects key=value, got {pair!r}")
        obj = override(obj, key.strip(), value.strip())
    return obj


def to_dict(obj: Any) -> Any:
    """JSON-ready dict of a dataclass tree (tuples become lists)."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (tuple, list)):
        return [to_dict(v) for v in obj]
    return obj


def from_dict(cls: type, data: dict, key: str | None = None) -> Any:
    """Inverse of ``to_dict`` for a dataclass type: every value is checked against its field's
    annotation (nested tables become nested dataclasses), unknown keys are errors; missing
    fields take their defaults. ``key`` names ``data`` in errors (default: the class name)."""
    if not dataclasses.is_dataclass(cls):
        return _tuplify(data)
    where = key or cls.__name__
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected {_describe(cls)}, got {data!r}")
    names = {f.name for f in dataclasses.fields(cls)}
    for name in data:
        if name not in names:
            raise _unknown(name, f"{where}.{name}" if key else f"{cls.__name__}.{name}", cls)
    hints = _hints(cls)
    kwargs = {name: _check(value, hints[name], None, f"{where}.{name}")
              for name, value in data.items()}
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (TypeError, ValueError, OverflowError) as exc:
        raise ConfigError(f"{where}: {exc}") from None


__all__ = ["apply_overrides", "from_dict", "override", "parse_path", "set_fields", "to_dict"]
