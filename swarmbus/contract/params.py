"""Plugin parameters: ``param()`` declares one with its doc and bounds, ``build_params`` checks a table against
them. A plugin's ``Params`` dataclass is what a profile's ``[nodes.NAME.params]`` table becomes."""

from __future__ import annotations

import dataclasses
import typing
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import msgspec

from swarmbus.contract.errors import SwarmbusError, unknown_name_message

if TYPE_CHECKING:
    from swarmbus.contract.plugin import Plugin


def param(default: Any, doc: str, *, ge: float | None = None, le: float | None = None,
          choices: Sequence[Any] | None = None) -> Any:
    """Declare a plugin parameter with its default, a line of doc and optional bounds or choices."""
    meta = {"doc": doc, "ge": ge, "le": le, "choices": tuple(choices) if choices else None}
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
        value = getattr(params, f.name)
        ge, le, choices = f.metadata.get("ge"), f.metadata.get("le"), f.metadata.get("choices")
        if choices and value not in choices:
            raise SwarmbusError(f"{where}.{f.name}' is {value!r}; allowed: {', '.join(map(repr, choices))}.")
        if ge is not None and value < ge or le is not None and value > le:
            bounds = " and ".join(b for b in (f">= {ge}" if ge is not None else "",
                                              f"<= {le}" if le is not None else "") if b)
            raise SwarmbusError(f"{where}.{f.name}' is {value!r}; it must be {bounds}.")
    return params


def _type_text(tp: Any) -> str:
    return tp.__name__ if isinstance(tp, type) else str(tp).replace("typing.", "")
