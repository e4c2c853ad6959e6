"""Shared validation machinery: strict pydantic records, YAML loading, error mapping.

Every user-facing configuration (vehicles, studies) is a subclass of
:class:`StrictModel`, loaded through :func:`validate`, so every bad value ends as
one :class:`~quadctl.errors.ConfigError` naming the field path.
"""

from __future__ import annotations

import difflib
from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ConfigDict, ValidationError, model_validator
from pydantic_core import PydanticCustomError

from quadctl.errors import ConfigError, format_path

__all__ = ["StrictModel", "validate", "load_yaml"]

M = TypeVar("M", bound=BaseModel)


class StrictModel(BaseModel):
    """Frozen pydantic model that rejects unknown keys with a did-you-mean hint."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=False, allow_inf_nan=False)

    @model_validator(mode="before")
    @classmethod
    def _reject_unknown_keys(cls, data: Any) -> Any:
        if isinstance(data, dict):
            allowed = set(cls.model_fields)
            for key in data:
                if not isinstance(key, str):
                    raise PydanticCustomError("bad_key", "keys must be strings, got {key}", {"key": repr(key)})
                if key not in allowed:
                    close = difflib.get_close_matches(key, sorted(allowed), n=1)
                    hint = f"did you mean '{close[0]}'? " if close else ""
                    raise PydanticCustomError(
                        "unknown_key",
                        "unknown key '{key}'; {hint}allowed: {allowed}",
                        {"key": key, "hint": hint, "allowed": ", ".join(sorted(allowed))},
                    )
        return data


_BOUND_WORDS = {
    "greater_than": ("gt", ">"),
    "greater_than_equal": ("ge", ">="),
    "less_than": ("lt", "<"),
    "less_than_equal": ("le", "<="),
}


def _message(err: Any) -> str:
    kind, ctx = err["type"], err.get("ctx") or {}
    if kind in _BOUND_WORDS:
        key, word = _BOUND_WORDS[kind]
        return f"must be {word} {ctx[key]}"
    if kind == "finite_number":
        return "must be a finite number"
    if kind in ("float_parsing", "float_type", "int_parsing", "int_type"):
        return "must be a number"
    if kind == "missing":
        return "required field is missing"
    msg = str(err["msg"])
    for lead in ("Value error, ", "Assertion failed, "):
        if msg.startswith(lead):
            msg = msg[len(lead) :]
    return msg


def _model_names() -> set[str]:
    """Class names of every StrictModel (pydantic puts the union member's name into error locations)."""
    names, todo = set(), [StrictModel]
    while todo:
        cls = todo.pop()
        names.add(cls.__name__)
        todo.extend(cls.__subclasses__())
    return names


def _first_error(exc: ValidationError, prefix: tuple[str | int, ...]) -> ConfigError:
    errors = exc.errors(include_url=False)
    # A union reports one error per member; the deepest location is the member the input was meant for.
    err = max(errors, key=lambda e: len(e["loc"]))
    loc = prefix + tuple(err["loc"])
    # pydantic reports which union member failed as an extra loc item, e.g.
    # ``inertia.list[float][0]``; those tags are noise to a user.
    tags = _model_names()
    loc = tuple(p for p in loc if not (isinstance(p, str) and ("[" in p or p.startswith("function-") or p in tags)))
    if err["type"] == "unknown_key":
        loc = (*loc, err["ctx"]["key"])
    value: object = ...
    # Our own validators already quote the value; pydantic's built-in checks do not.
    if err["type"] not in ("missing", "unknown_key", "value_error") and "input" in err:
        inp = err["input"]
        if not isinstance(inp, dict | list) or len(repr(inp)) < 80:
            value = inp
    return ConfigError(format_path(loc), _message(err), value)


def validate(model: type[M], data: Any, *, prefix: tuple[str | int, ...] = ()) -> M:
    """Validate *data* against *model*; every failure becomes a :class:`ConfigError`.

    Parameters
    ----------
    model : type of StrictModel
        The record to build.
    data : object
        A mapping (usually parsed YAML).
    prefix : tuple
        Location of *data* inside a larger document, prepended to error paths.
    """
    if not isinstance(data, dict):
        raise ConfigError(format_path(prefix), "expected a mapping of keys to values", type(data).__name__)
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise _first_error(exc, prefix) from None
    except (TypeError, ValueError, OverflowError) as exc:  # defensive: a validator bug must still be a ConfigError
        raise ConfigError(format_path(prefix), str(exc)) from exc


def load_yaml(path: str | Path) -> Any:
    """Read a YAML file with the safe loader.

    Raises
    ------
    ConfigError
        If the file is missing, unreadable, empty or not valid (safe) YAML.
    """
    p = Path(path)
    if not p.is_file():
        raise ConfigError(str(p), "file not found")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(str(p), f"cannot read file ({exc})") from exc
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        first = str(exc).strip().splitlines()
        raise ConfigError(str(p), "invalid YAML: " + " ".join(s.strip() for s in first[:3])) from exc
    if data is None:
        raise ConfigError(str(p), "file is empty")
    return data
