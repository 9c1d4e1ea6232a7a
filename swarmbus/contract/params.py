"""Plugin parameters: ``param()`` declares one with its doc and bounds, ``build_params`` checks a table against
them. A plugin's ``Params`` dataclass is what a profile's ``[nodes.NAME.params]`` table becomes.

Every number is finite by default: NaN and infinity are refused in a float parameter and in every float inside
a list, tuple or table parameter, because a comparison with NaN is always false and would switch a limit off
(a coil's ``max_current_A = [nan, nan, nan]``). A parameter that means something by infinity says so with
``param(..., finite=False)``; its bounds still hold, and NaN never passes a bound. Bounds (``ge``, ``le``)
apply to a number and to each number inside a list or tuple.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import msgspec

from swarmbus.contract.errors import SwarmbusError, unknown_name_message

if TYPE_CHECKING:
    from swarmbus.contract.plugin import Plugin


def param(default: Any, doc: str, *, ge: float | None = None, le: float | None = None,
          choices: Sequence[Any] | None = None, finite: bool = True) -> Any:
    """Declare a plugin parameter with its default, a line of doc and optional bounds or choices.

    ``finite=False`` lets the parameter (and the numbers inside it) be infinite or NaN; by default a profile
    that gives either is refused at ``swarmbus check``.
    """
    meta = {"doc": doc, "ge": ge, "le": le, "choices": tuple(choices) if choices else None, "finite": finite}
    if isinstance(default, (list, dict)):
        return dataclasses.field(default_factory=lambda: type(default)(default), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


@dataclass
class NoParams:
    """A plugin without parameters."""


def build_params(cls: type[Plugin], values: dict[str, Any], where: str) -> Any:
    """The plugin's ``Params`` dataclass built from a table, with every key, type and bound checked."""
    fields = {f.name: f for f in dataclasses.fields(cls.Params)}
    where = where.rstrip("'")
    for key in values:
        if key not in fields:
            msg = unknown_name_message("parameter", key, sorted(fields), of=f"of plugin {cls.name!r}")
            raise SwarmbusError(f"{where}.{key}': {msg}")
    try:
        params = msgspec.convert(values, cls.Params, strict=False)
    except msgspec.ValidationError as exc:
        text = str(exc)
        key = text.rsplit("at `$.", 1)[-1].rstrip("`") if "at `$." in text else ""
        hints = typing.get_type_hints(cls.Params)
        allowed = f" The parameter is declared as {_type_text(hints.get(key.split('[')[0].split('.')[0]))}." \
            if key else ""
        raise SwarmbusError(f"{where}.{key}': {text.split(' - at ')[0]}.{allowed}") from None
    for f in dataclasses.fields(cls.Params):
        check_value(f, getattr(params, f.name), f"{where}.{f.name}'")
    return params


def check_value(f: dataclasses.Field[Any], value: Any, where: str) -> None:
    """Refuse a value outside the field's choices, a non-finite number where it must be finite, or one
    outside its bounds; ``where`` ends with the key, as in ``"p.toml: key 'nodes.coil.params.max_current_A'"``."""
    ge, le, choices = f.metadata.get("ge"), f.metadata.get("le"), f.metadata.get("choices")
    if choices and value not in choices:
        raise SwarmbusError(f"{where} is {value!r}; allowed: {', '.join(map(repr, choices))}.")
    numbers = list(_numbers(value))
    if f.metadata.get("finite", True):
        for path, number in numbers:
            if isinstance(number, float) and not math.isfinite(number):
                what = f"{value!r}: item {path} is {number!r}," if path else f"{number!r},"
                raise SwarmbusError(f"{where} is {what} not a finite number; give a finite number"
                                    f"{_bounds_text(ge, le, ' ')}. NaN and infinity are refused because a limit "
                                    f"compared with them never holds (a declaration that means something by them "
                                    f"says param(..., finite=False)).")
    if ge is None and le is None:
        return
    for path, number in numbers if isinstance(value, (list, tuple)) else numbers[:1]:
        # written so that NaN fails: every comparison with NaN is false
        if not ((ge is None or number >= ge) and (le is None or number <= le)):
            at = f" (item {path} is {number!r})" if path else ""
            raise SwarmbusError(f"{where} is {value!r}{at}; it must be{_bounds_text(ge, le, ' ')}.")


def _bounds_text(ge: float | None, le: float | None, lead: str = "") -> str:
    bounds = " and ".join(b for b in (f">= {ge}" if ge is not None else "", f"<= {le}" if le is not None else "")
                          if b)
    return f"{lead}{bounds}" if bounds else ""


def _numbers(value: Any, path: str = "") -> list[tuple[str, float]]:
    """Every int or float inside ``value`` (lists, tuples and tables walked) with its index path, bools left out."""
    if isinstance(value, bool):
        return []
    if isinstance(value, (int, float)):
        return [(path, value)]
    out: list[tuple[str, float]] = []
    if isinstance(value, (list, tuple)):
        for i, item in enumerate(value):
            out.extend(_numbers(item, f"{path}[{i}]"))
    elif isinstance(value, dict):
        for key, item in value.items():
            out.extend(_numbers(item, f"{path}.{key}" if path else str(key)))
    return out


def _type_text(tp: Any) -> str:
    return tp.__name__ if isinstance(tp, type) else str(tp).replace("typing.", "")
