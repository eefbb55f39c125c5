"""Validation by pydantic v2: the project's number types, the model base and one error adapter.

Every input the project reads (env keywords, disturbance specs, scenario and hyperparameter files,
gains, model cards) is a pydantic model built on ``Model`` (or a pydantic dataclass with
``CONFIG``). ``validated`` runs one and turns pydantic's ``ValidationError`` into the project's
``ValueError``: ``"<file>: <key with its index, e.g. disturbances[2].sigma> <reason>"``.

Reasons come from, in order: the validators' own messages; the field's ``description`` ("must be
<description>, got <value>"); then a short wording of pydantic's error type.
"""

from __future__ import annotations

import types
import typing
from collections.abc import Callable, Mapping
from functools import cache
from typing import Annotated, Any, ClassVar

import numpy as np
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, Strict, TypeAdapter, ValidationError
from pydantic.fields import FieldInfo

from ubvms_gym.io import cut, short
from ubvms_gym.io import read_yaml as read_yaml  # re-exported: its home before the io module had it

#: Config of every model: unknown keys rejected, instances immutable (so they compare and hash).
CONFIG = ConfigDict(extra="forbid", frozen=True)
#: The same for pydantic dataclasses (``@dataclass(frozen=True, config=DATACLASS_CONFIG)``).
DATACLASS_CONFIG = ConfigDict(extra="forbid")


def is_scalar(value: Any) -> bool:
    """Whether ``value`` is one number-like item: not a list, tuple or array of one or more axes.

    A 0-d NumPy array (``np.array(0.3)``) is a scalar, as NumPy's own scalars are.
    """
    return not isinstance(value, (list, tuple, np.ndarray)) or (isinstance(value, np.ndarray) and value.ndim == 0)


def _unwrap_numpy(value: Any) -> Any:
    # NumPy scalars and 0-d arrays are numbers to a caller (np.float64 already is a float); their
    # item is checked as any Python value would be, so np.bool_ stays a bool and np.bytes_ bytes.
    return (
        value.item() if isinstance(value, np.generic) or (isinstance(value, np.ndarray) and value.ndim == 0) else value
    )


_UNORDERED: tuple[type, ...] = (set, frozenset, type(iter(set())))


def refuse_unordered(value: Any) -> Any:
    """``value``, unless a set, a frozenset or an iterator over one: ValueError ``must be a list (its
    entries in order), got a set ...`` (prefix the name)."""
    if isinstance(value, _UNORDERED):
        raise ValueError(f"must be a list (its entries in order), got a {type(value).__name__} {short(value)}")
    return value


#: Metadata of a field whose entries are in order (a pose, link lengths, look-ahead steps): pydantic's
#: lax tuple and list take a set too, in hash order (``{0.3, -0.2, 0.1}`` became (0.3, 0.1, -0.2)).
#: Sets, frozensets and their iterators are refused, naming the field.
Ordered = BeforeValidator(refuse_unordered)


def numeric_array(value: Any, name: str) -> np.ndarray:
    """``value`` as an ndarray of real numbers (dtype kind int, unsigned or float, as NumPy reads it).

    Bools, strings, bytes, complex numbers, datetimes and objects raise ValueError naming ``name``
    and the dtype (NumPy would cast them silently: ``"0.5"`` to 0.5, ``1+2j`` to 1). An ndarray is
    returned as it is (O(1)); anything else is converted once.
    """
    try:
        a = value if type(value) is np.ndarray else np.asarray(value)
    except (ValueError, TypeError) as exc:
        raise ValueError(f"{name} must be an array of numbers: {cut(str(exc), 200)}") from None
    if a.dtype.kind not in "iuf":
        raise ValueError(f"{name} must be numbers, got dtype {a.dtype}")
    return a


#: A finite float; ints, NumPy scalars and 0-d arrays are accepted, bools, bytes and strings are not
#: (strict, except in lax mode).
Number = Annotated[float, BeforeValidator(_unwrap_numpy), Strict(), Field(allow_inf_nan=False)]
#: A float that may be inf or NaN (the caller's validator decides which it accepts).
AnyFloat = Annotated[float, BeforeValidator(_unwrap_numpy), Strict()]
#: An integer; bools and floats are not integers (strict, except in lax mode).
Integer = Annotated[int, BeforeValidator(_unwrap_numpy), Strict()]
#: True or False (np.bool_ too); not 0, 1 or strings.
StrictBool = Annotated[bool, BeforeValidator(_unwrap_numpy), Strict()]


class Model(BaseModel):
    """Base of the project's models: unknown keys rejected naming them and the valid ones, frozen.

    ``unknown_keys`` words the rejection after the model's path (``{keys}`` the unknown names as a
    list, ``{names}`` the same comma-separated, ``{valid}`` the valid names); with ``key_label``
    set it stands alone. Pydantic dataclasses may set both too.
    """

    model_config = CONFIG
    unknown_keys: ClassVar[str] = "has unknown key(s) {keys}; valid: {valid}"
    #: When set, a field's errors name it as ``<key_label> '<name>'`` instead of by its path.
    key_label: ClassVar[str | None] = None

    def __getitem__(self, key: str) -> Any:
        """Read access by key, as for the plain dicts these models replace."""
        if key not in type(self).model_fields:
            raise KeyError(key)
        return getattr(self, key)


# ----------------------------------------------------------------------------------------------
# The adapter: pydantic errors -> one ValueError message


class _Walk(typing.NamedTuple):
    loc: tuple[str | int, ...]  # the user's path: union tags removed
    tp: Any  # the schema type reached (None when a segment was not found)
    info: FieldInfo | None  # the field the path ends at (or, past an index, the field indexed)
    tag: str | None  # the last discriminated-union tag passed (a disturbance type)


def _strip(tp: Any) -> Any:
    """``tp`` without ``Annotated`` and ``None``; the union members stay."""
    while True:
        if typing.get_origin(tp) is Annotated:
            tp = typing.get_args(tp)[0]
        elif typing.get_origin(tp) in (typing.Union, types.UnionType):
            members = [a for a in typing.get_args(tp) if a is not type(None)]
            if len(members) != 1:
                return typing.Union[tuple(members)]  # noqa: UP007
            tp = members[0]
        else:
            return tp


def _described(tp: Any) -> FieldInfo | None:
    """The ``Field(description=...)`` in ``tp``'s ``Annotated`` metadata (also under ``| None``)."""
    while True:
        if typing.get_origin(tp) is Annotated:
            tp, *meta = typing.get_args(tp)
            found = [m for m in meta if isinstance(m, FieldInfo) and m.description]
            if found:
                return found[0]
        elif typing.get_origin(tp) in (typing.Union, types.UnionType) and type(None) in typing.get_args(tp):
            tp = next(a for a in typing.get_args(tp) if a is not type(None))
        else:
            return None


def _fields(tp: Any) -> dict[str, FieldInfo] | None:
    return getattr(tp, "__pydantic_fields__", None) if isinstance(tp, type) else None


def _member(tp: Any, part: str | int) -> Any:
    """The member of union ``tp`` that pydantic labels ``part`` in a loc (its tag), or None."""
    for m in typing.get_args(tp) if typing.get_origin(tp) is typing.Union else ():
        meta = typing.get_args(m)[1:] if typing.get_origin(m) is Annotated else ()
        if any(getattr(x, "tag", None) == part for x in meta):
            return m
        field = (_fields(_strip(m)) or {}).get("type")
        if field is not None and typing.get_args(field.annotation) == (part,):
            return m
    return None


def _walk(root: Any, loc: tuple[str | int, ...]) -> _Walk:
    """Follow ``loc`` through the schema of ``root``, dropping the union tags from the path."""
    tp, info, tag, out = root, None, None, []
    for k, part in enumerate(loc):
        tp = _strip(tp)
        if _member(tp, part) is not None:
            tp, tag = _member(tp, part), str(part)
            continue
        fields, args = _fields(tp), typing.get_args(tp)
        out.append(part)
        if fields is not None and part in fields:
            info, tp = fields[part], fields[part].annotation
            info = info if info.description else (_described(tp) or info)
        elif isinstance(part, int) and typing.get_origin(tp) in (tuple, list) and args:
            tp = args[0] if len(args) == 1 or args[1] is Ellipsis else args[min(part, len(args) - 1)]
            info = _described(tp)
        elif typing.get_origin(tp) is dict and len(args) == 2:
            tp, info = args[1], _described(args[1])
        else:
            return _Walk((*out, *loc[k + 1 :]), None, info, tag)
    return _Walk(tuple(out), _strip(tp), info, tag)


def _path(loc: tuple[str | int, ...], root: Any) -> str:
    """``disturbances[2].sigma`` from pydantic's ``loc`` (its union tags are not part of the path: the
    walk needs them to reach a member's fields); an index into a field with ``labels`` also names
    the entry (``reference.start[1] (y)``)."""
    text = ""
    for k, part in enumerate(loc):
        if _member(_strip(_walk(root, loc[:k]).tp), part) is not None:
            continue  # a discriminated union's tag
        if isinstance(part, int):
            info = _walk(root, loc[:k]).info
            extra = info.json_schema_extra if info is not None else None
            labels = extra.get("labels") if isinstance(extra, dict) else None
            text += f"[{part}]" + (f" ({labels[part]})" if isinstance(labels, list) and part < len(labels) else "")
        else:
            text += ("." if text else "") + str(part)
    return text


def _labelled(root: Any, loc: tuple[str | int, ...]) -> str | None:
    """``"<key_label> '<key>'"`` (``gain 'kp[0]'``) when ``loc`` runs through a field of a model with a
    ``key_label`` (the deepest such), else None."""
    for j in range(len(loc) - 1, -1, -1):
        owner = _walk(root, loc[:j]).tp
        label = getattr(owner, "key_label", None)
        if label and isinstance(loc[j], str):
            return f"{label} {_path(loc[j:], owner)!r}"
    return None


_KIND = {
    "float": "a number",
    "int": "an integer",
    "bool": "true or false",
    "string": "a string",
    "dict": "a dict",
    "model": "a dict",
    "dataclass": "a dict",
    "tuple": "a list",
    "list": "a list",
}


def _reason(err: Mapping[str, Any], info: FieldInfo | None) -> str:
    """``must be ...`` for one of pydantic's own error types."""
    kind, ctx, value = err["type"], err.get("ctx") or {}, err["input"]
    if info is not None and info.description:
        return f"must be {info.description}, got {short(value)}"
    for prefix, noun in _KIND.items():
        if kind.startswith(prefix):
            return f"must be {noun}, got {short(value)}"
    bounds = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<", "less_than_equal": "<="}
    if kind in bounds:
        return f"must be {bounds[kind]} {next(iter(ctx.values())):g}, got {short(value)}"
    if kind == "finite_number":
        return f"must be finite, got {short(value)}"
    return f"{err['msg'][0].lower()}{err['msg'][1:]}, got {short(value)}"


def _choices(expected: str) -> str:
    # pydantic words Literal choices as "'a', 'b' or 'c'": shown as the list the old checks printed.
    return "[" + expected.replace(" or ", ", ") + "]"


def _join(path: str, text: str) -> str:
    """``"<path> <text>"``; without a path (the input itself), ``text`` without a leading is/has."""
    return f"{path} {text}" if path else text.removeprefix("is ").removeprefix("has ")


#: Errors one message words (the rest are counted) and the longest message (cut beyond, saying so):
#: a large input with an error in every item would otherwise give a message as large.
MAX_ERRORS = 20
MAX_MESSAGE = 2000


def describe(exc: ValidationError, root: Any, what: str = "the input") -> str:
    """One message for ``exc``'s errors (``"; "``-separated, the first ``MAX_ERRORS``, at most
    ``MAX_MESSAGE`` characters), validating against ``root``."""
    messages: list[str] = []
    unknown: dict[tuple, tuple[tuple, list[str]]] = {}
    errors = exc.errors(include_url=False)
    for err in errors[:MAX_ERRORS]:
        w = _walk(root, tuple(err["loc"]))
        path, kind = _path(tuple(err["loc"]), root), err["type"]
        parent, key = _path(tuple(err["loc"])[:-1], root), (w.loc[-1] if w.loc else None)
        labelled = _labelled(root, tuple(err["loc"]))
        if labelled and kind not in ("missing", "extra_forbidden"):
            path = labelled  # e.g. "plant parameter 'm1'", as the checks before pydantic said
        if kind in ("extra_forbidden", "unexpected_keyword_argument"):
            unknown.setdefault(w.loc[:-1], (tuple(err["loc"][:-1]), []))[1].append(str(key))
            continue
        if kind in ("value_error", "assertion_error"):
            text = _join(path, str(err["ctx"]["error"]))
        elif kind == "missing" and isinstance(key, int):  # a list too short
            owner = _labelled(root, tuple(err["loc"][:-1])) or parent
            text = _join(owner, _reason(err, _walk(root, tuple(err["loc"][:-1])).info))
        elif kind == "missing":
            ann = _strip(w.info.annotation) if w.info is not None else None
            if typing.get_origin(ann) is typing.Literal:
                text = _join(parent, f"is missing required key {key!r}; valid values: {list(typing.get_args(ann))}")
            elif w.tag is not None:
                text = _join(parent, f"(type {w.tag!r}) is missing required field {key!r}")
            else:
                text = _join(parent, f"is missing required key {key!r}")
        elif kind == "literal_error":
            text = _join(parent, f"has unknown {key} {short(err['input'])}; valid: ")
            text += _choices(err["ctx"]["expected"])
        elif kind == "union_tag_invalid":
            name = err["ctx"]["discriminator"].strip("'")
            text = _join(
                path, f"has unknown {name} {err['ctx']['tag']!r}; valid: {_choices(err['ctx']['expected_tags'])}"
            )
        elif kind == "union_tag_not_found":
            name = err["ctx"]["discriminator"].strip("'")
            text = _join(path, f"is missing required key {name!r}")
        elif not w.loc and kind.endswith("_type") and kind.split("_")[0] in ("model", "dict", "dataclass"):
            text = f"{what} must be a mapping, got {type(err['input']).__name__}"
        else:
            text = _join(path, _reason(err, w.info))
        messages.append(text)
    for raw, names in unknown.values():
        owner = _walk(root, raw).tp
        fields = _fields(owner) or {}
        template = getattr(owner, "unknown_keys", Model.unknown_keys)
        msg = template.format(keys=sorted(names), names=", ".join(map(repr, sorted(names))), valid=sorted(fields))
        # With a key_label (plant parameters, reward weights) the template names the thing: no path.
        messages.insert(0, msg if getattr(owner, "key_label", None) else _join(_path(raw, root), msg))
    text = "; ".join(dict.fromkeys(messages))
    if len(errors) > MAX_ERRORS:
        text += f"; and {len(errors) - MAX_ERRORS} more errors (the first {MAX_ERRORS} shown)"
    return cut(text, MAX_MESSAGE)


@cache
def _adapter(root: Any) -> TypeAdapter:
    return TypeAdapter(root)


def validated(root: Any, data: Any, where: str = "", *, strict: bool | None = None, what: str = "the input") -> Any:
    """``data`` validated as ``root`` (a model, dataclass or type); ValueError with the project's message.

    ``where`` (a file, or ``file: entry``) prefixes the message; ``strict=False`` coerces strings to
    numbers (for command lines); ``what`` names the whole input when it is not a mapping.
    """
    try:
        return _adapter(root).validate_python(data, strict=strict)
    except ValidationError as exc:
        msg = describe(exc, root, what)
        raise ValueError(f"{where}: {msg}" if where else msg) from None


def reject_unknown(valid: Callable[[], list[str]] | list[str], given: Any, template: str) -> None:
    """Raise ValueError worded by ``template`` for the keys of ``given`` not in ``valid``."""
    valid = valid() if callable(valid) else valid
    names = sorted(set(given) - set(valid), key=str)
    if names:
        raise ValueError(template.format(keys=names, names=", ".join(map(repr, names)), valid=valid))
