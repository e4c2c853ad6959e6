"""Shared validation machinery: strict pydantic records, YAML loading, error mapping.

Every user-facing configuration (vehicles, studies) is a subclass of
:class:`StrictModel`, loaded through :func:`validate`, so every bad value ends as
one :class:`~quadctl.errors.ConfigError` naming the field path.
"""

from __future__ import annotations

import difflib
import re
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal, TypeVar, get_args, get_origin

import yaml
from pydantic import AfterValidator, BaseModel, ConfigDict, ValidationError, model_validator
from pydantic_core import PydanticCustomError

from quadctl.errors import ConfigError, ConfigErrorKind, format_path

__all__ = ["StrictModel", "Record", "validate", "load_yaml", "parse_yaml", "MAX_YAML_NODES", "Matrix"]

M = TypeVar("M", bound=BaseModel)


def _rectangular(rows: list[list[float]]) -> list[list[float]]:
    if len({len(r) for r in rows}) > 1:
        lengths = ", ".join(str(len(r)) for r in rows)
        raise ValueError(f"rows of different lengths ({lengths} numbers): every row of a matrix has the same length")
    return rows


#: A matrix in a study, vehicle or gain file: rows of numbers, all of one length.
Matrix = Annotated[list[list[float]], AfterValidator(_rectangular)]


class StrictModel(BaseModel):
    """Frozen pydantic model that rejects unknown keys with a did-you-mean hint."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=False, allow_inf_nan=False, defer_build=True)

    # The field names, and those that may hold a boolean: fixed per class, so derived once when the class
    # is built rather than on every validation (a sweep validates thousands of documents).
    _allowed: ClassVar[frozenset[str]] = frozenset()
    _bool_ok: ClassVar[frozenset[str]] = frozenset()

    @classmethod
    def __pydantic_init_subclass__(cls, **kwargs: Any) -> None:
        super().__pydantic_init_subclass__(**kwargs)
        cls._allowed = frozenset(cls.model_fields)
        cls._bool_ok = frozenset(k for k, f in cls.model_fields.items() if _admits_bool(f.annotation))

    @model_validator(mode="before")
    @classmethod
    def _reject_unknown_keys(cls, data: Any) -> Any:
        if isinstance(data, dict):
            allowed = cls._allowed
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
                # Booleans are not numbers (pydantic's lax mode would read `rate_hz: true` as 1 Hz).
                if key not in cls._bool_ok and _has_bool(data[key]):
                    raise PydanticCustomError("bool_not_number", "{key}: a boolean is not a number here", {"key": key})
        return data


class Record(StrictModel):
    """A frozen record that is both a schema section and a plain value type.

    Built directly (``Bounds(position=5.0)``, positional arguments in field
    order allowed) it validates like the schema and raises
    :class:`~quadctl.errors.ConfigError` under ``_path`` (e.g.
    ``simulation.bounds.position``); inside a study it validates as part of the
    document, with the document's full paths.
    """

    _path: ClassVar[str] = ""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        names = list(type(self).model_fields)
        if len(args) > len(names):
            raise TypeError(f"{type(self).__name__} takes at most {len(names)} positional arguments")
        for name, value in zip(names, args, strict=False):
            if name in kwargs:
                raise TypeError(f"{type(self).__name__} got {name!r} twice")
            kwargs[name] = value
        try:
            super().__init__(**kwargs)
        except ValidationError as exc:
            # pydantic also calls this __init__ for a record nested in a document; the error then keeps
            # its location inside the record so the document's error can name the full path.
            inner = _first_error(exc, ())
            prefix = tuple(self._path.split(".")) if self._path else ()
            inside = inner.loc or ()
            err = ConfigError(format_path(prefix + inside), inner.message, inner.value, kind=inner.kind)
            err.loc = inside
            raise err from None


def _admits_bool(annotation: Any) -> bool:
    text = str(annotation)
    return "bool" in text or "Any" in text


def _has_bool(value: Any) -> bool:
    if isinstance(value, bool):
        return True
    if isinstance(value, list | tuple):
        for v in value:
            if isinstance(v, bool) or (isinstance(v, list | tuple) and _has_bool(v)):
                return True
    return False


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
    if kind == "bool_not_number":
        return "a boolean (true/false) is not a number here"
    if kind == "union_tag_invalid":
        tags = [t.strip().strip("'") for t in str(ctx.get("expected_tags", "")).split(",")]
        close = difflib.get_close_matches(str(ctx.get("tag", "")), tags, n=1)
        hint = f"did you mean '{close[0]}'? " if close else ""
        return f"{hint}must be one of {', '.join(tags)}"
    msg = str(err["msg"])
    for lead in ("Value error, ", "Assertion failed, "):
        if msg.startswith(lead):
            msg = msg[len(lead) :]
    return msg


def _model_names() -> set[str]:
    """Union-member tags pydantic puts into error locations: every StrictModel's class name, and the
    discriminator values (``type: lqr``) of the tagged unions."""
    names: set[str] = set()
    todo: list[type[BaseModel]] = [StrictModel]
    while todo:
        cls = todo.pop()
        names.add(cls.__name__)
        kind = cls.model_fields.get("type")
        if kind is not None and get_origin(kind.annotation) is Literal:
            names.update(str(a) for a in get_args(kind.annotation))
        todo.extend(cls.__subclasses__())
    return names


_TYPE_TAGS = frozenset({"float", "int", "str", "bool", "none", "list", "tuple", "dict"})


def _is_union_tag(part: str, model_names: set[str]) -> bool:
    return "[" in part or part.startswith(("function-", "constrained-")) or part in model_names or part in _TYPE_TAGS


def _strip_tags(loc: tuple[str | int, ...]) -> tuple[str | int, ...]:
    tags = _model_names()
    return tuple(p for p in loc if not (isinstance(p, str) and _is_union_tag(p, tags)))


def _first_error(exc: ValidationError, prefix: tuple[str | int, ...]) -> ConfigError:
    errors = exc.errors(include_url=False)
    # A union reports one error per member; the deepest location is the member the input was meant for,
    # and among equals our own diagnoses (unknown key, ...) beat "input should be a list".
    err = max(errors, key=lambda e: (len(e["loc"]), not str(e["type"]).endswith("_type")))
    loc = prefix + tuple(err["loc"])
    nested = (err.get("ctx") or {}).get("error")
    if err["type"] == "value_error" and isinstance(nested, ConfigError) and nested.loc is not None:
        # A Record validated inside a document (see Record.__init__): its own location continues ours.
        loc = _strip_tags(loc) + nested.loc
        return ConfigError(format_path(loc), nested.message, nested.value, kind=nested.kind)
    # pydantic reports which union member failed as an extra loc item, e.g.
    # ``inertia.list[float][0]``; those tags are noise to a user.
    loc = _strip_tags(loc)
    if err["type"] in ("unknown_key", "bool_not_number"):
        loc = (*loc, err["ctx"]["key"])
    loc_inside = loc[len(prefix) :]
    value: object = ...
    # Our own validators already quote the value; pydantic's built-in checks do not. Containers are
    # never repr'd whole: an input can be arbitrarily large (a YAML alias bomb).
    if err["type"] not in ("missing", "unknown_key", "value_error") and "input" in err:
        inp = err["input"]
        if not isinstance(inp, dict | list | tuple):
            value = inp
    if err["type"] == "union_tag_invalid":
        loc = (*loc, err["ctx"]["discriminator"].strip("'"))
        value = err["ctx"]["tag"]
    kind: ConfigErrorKind = "invalid"
    if err["type"] == "missing":
        kind = "missing"
    elif err["type"] == "unknown_key":
        kind = "unknown"
    out = ConfigError(format_path(loc), _message(err), value, kind=kind)
    out.loc = loc_inside
    return out


# Text that Python's float() would read as a number YAML 1.2 does not write: digit groups with underscores
# (0_15, which YAML 1.1 read as the octal 13) or base-60 colons (1:30). pydantic's lax mode would coerce it.
_NUMBER_TEXT = re.compile(r"^[-+]?[0-9][0-9]*(?:[_:][0-9]+)+(?:\.[0-9_]*)?(?:[eE][-+]?[0-9]+)?$")


def _refuse_number_text(node: Any, path: tuple[str | int, ...]) -> None:
    """Refuse a string that is a malformed number anywhere in a document (see :data:`_NUMBER_TEXT`)."""
    stack = [(node, path)]
    while stack:
        item, where = stack.pop()
        if isinstance(item, dict):
            stack.extend((v, (*where, k)) for k, v in item.items())
        elif isinstance(item, list):
            stack.extend((v, (*where, i)) for i, v in enumerate(item))
        elif isinstance(item, str) and _NUMBER_TEXT.match(item.strip()):
            raise ConfigError(
                format_path(where), "is not a number as YAML writes one (no underscores, no base-60 colons)", item
            )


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
    _refuse_number_text(data, prefix)
    # Only pydantic's own verdicts become ConfigErrors: a bug inside a validator (a TypeError, say)
    # must surface as the bug it is, not as a user's mistake at the document root.
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise _first_error(exc, prefix) from None


#: Most nodes a YAML document may expand to (aliases counted at every use): a study is a few hundred.
MAX_YAML_NODES = 100_000

#: Largest YAML input (a study, vehicle or gain file; a --set value) [characters, about bytes]: refused up
#: front, before parsing (a real study is a few KB; a 5 MB one would take a minute to parse).
MAX_YAML_BYTES = 1 << 20


_INT, _FLOAT = "tag:yaml.org,2002:int", "tag:yaml.org,2002:float"


def _yaml12(base: type[yaml.SafeLoader]) -> type[yaml.SafeLoader]:
    """``base`` with YAML 1.2's numbers: PyYAML follows YAML 1.1, where ``0_15`` is the octal 13, ``010``
    is 8 and ``1:30`` is 90 (base 60), and ``1e3`` is a string. Here an integer is decimal (or
    ``0x``/``0o``), a float is decimal with an optional exponent, ``.inf`` or ``.nan``; anything else
    stays a string and fails the schema's number check, naming the field."""

    class Loader(base):
        yaml_implicit_resolvers: ClassVar[dict[Any, list[tuple[str, Any]]]] = {
            first: [(tag, rx) for tag, rx in resolvers if tag not in (_INT, _FLOAT)]
            for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
        }

    Loader.add_implicit_resolver(_INT, re.compile(r"^(?:[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+)$"), list("-+0123456789"))
    Loader.add_implicit_resolver(
        _FLOAT,
        re.compile(
            r"^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$"
        ),
        list("-+0123456789."),
    )
    Loader.add_constructor(_INT, _construct_int)
    Loader.add_constructor(_FLOAT, _construct_float)
    return Loader


def _construct_int(loader: yaml.SafeLoader, node: yaml.ScalarNode) -> int:
    text = str(loader.construct_scalar(node))
    if text.startswith(("0x", "0o")):
        return int(text, 0)
    return int(text)


def _construct_float(loader: yaml.SafeLoader, node: yaml.ScalarNode) -> float:
    text = str(loader.construct_scalar(node)).lower()
    return float(text.replace(".inf", "inf").replace(".nan", "nan"))


#: The pure-Python safe loader, and the same on libyaml's parser where PyYAML was built with it: the
#: crazyflie preset's identified covariances are ~1100 nodes, and parsing it took 0.41 s of the default
#: report in Python, 0.04 s with libyaml composing (cProfile, 2026-12-21). The same resolvers and
#: constructors, so the same values.
_Loader = _yaml12(yaml.SafeLoader)
_FastLoader = _yaml12(yaml.CSafeLoader) if getattr(yaml, "__with_libyaml__", False) else _Loader


def parse_yaml(text: str, source: str) -> Any:
    """Parse YAML text with the safe loader, refusing what ``yaml.safe_load`` lets through.

    * a document whose aliases expand to more than :data:`MAX_YAML_NODES` nodes (a "billion
      laughs" bomb) or that refers to itself, counted on the composed node graph before anything
      is constructed;
    * a key repeated in one mapping (``safe_load`` keeps the last silently), named with its path.

    Raises
    ------
    ConfigError
        Naming ``source`` (or the duplicate key's path) and what is wrong.
    """
    if len(text) > MAX_YAML_BYTES:
        raise ConfigError(
            source,
            f"{len(text)} characters: larger than the {MAX_YAML_BYTES // 2**20} MiB a study, vehicle or gain file "
            "may be (a real one is a few KB)",
        )
    try:
        yaml.reader.Reader(text)  # refuses a NUL or control character before any parsing (as libyaml does not)
        if _FastLoader is not _Loader:
            try:
                return _parse(_FastLoader, text, source)
            except yaml.YAMLError:
                pass  # said below by the Python parser, whose messages name the line and the column alike
        return _parse(_Loader, text, source)
    except yaml.YAMLError as exc:
        first = str(exc).strip().splitlines()
        raise ConfigError(source, "invalid YAML: " + " ".join(s.strip() for s in first[:3])) from None


def _parse(loader_class: type[yaml.SafeLoader], text: str, source: str) -> Any:
    """Compose the document, check it (:func:`_check_nodes`), construct it; a YAML error propagates."""
    loader = loader_class(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _check_nodes(node, source)
        return loader.construct_document(node)
    finally:
        loader.dispose()


def _check_nodes(root: yaml.Node, source: str) -> None:
    """Expanded size (aliases at every use), cycles and duplicate keys of a composed document."""
    size: dict[int, int] = {}
    # Iterative post-order walk: deep nesting must not exhaust Python's recursion limit.
    stack: list[tuple[yaml.Node, tuple[str | int, ...], bool]] = [(root, (), False)]
    on_path: set[int] = set()
    while stack:
        node, path, done = stack.pop()
        key = id(node)
        if done:
            on_path.discard(key)
            children = _children(node)
            total = 1 + sum(size[id(c)] for _, c in children)
            if total > MAX_YAML_NODES:
                raise ConfigError(
                    source,
                    f"the document expands to more than {MAX_YAML_NODES} nodes (through YAML aliases); refused",
                )
            size[key] = total
            continue
        if key in size:
            continue
        if key in on_path:
            raise ConfigError(format_path(path) if path else source, "a YAML alias refers to itself; refused")
        on_path.add(key)
        stack.append((node, path, True))
        if isinstance(node, yaml.MappingNode):
            seen: dict[str, int] = {}
            for k, _ in node.value:
                if isinstance(k, yaml.ScalarNode) and k.value != "<<":
                    if k.value in seen:
                        raise ConfigError(
                            format_path((*path, k.value)),
                            f"duplicate key in one mapping (lines {seen[k.value]} and {k.start_mark.line + 1})",
                        )
                    seen[k.value] = k.start_mark.line + 1
        for label, child in _children(node):
            stack.append((child, (*path, label), False))


def _children(node: yaml.Node) -> list[tuple[str | int, yaml.Node]]:
    if isinstance(node, yaml.MappingNode):
        out: list[tuple[str | int, yaml.Node]] = []
        for k, v in node.value:
            out.append((str(k.value) if isinstance(k, yaml.ScalarNode) else "?", k))
            out.append((str(k.value) if isinstance(k, yaml.ScalarNode) else "?", v))
        return out
    if isinstance(node, yaml.SequenceNode):
        return list(enumerate(node.value))
    return []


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
        size = p.stat().st_size
    except OSError as exc:
        raise ConfigError(str(p), f"cannot read file ({exc.strerror})") from None
    if size > MAX_YAML_BYTES:
        raise ConfigError(
            str(p), f"{size} bytes: larger than the {MAX_YAML_BYTES // 2**20} MiB a study, vehicle or gain file may be"
        )
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(str(p), f"cannot read file ({exc})") from exc
    data = parse_yaml(text, str(p))
    if data is None:
        raise ConfigError(str(p), "file is empty")
    return data
