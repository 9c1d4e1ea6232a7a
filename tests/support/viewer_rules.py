"""The rules by which Foxglove-compatible viewers (Lichtblick, Foxglove) turn a JSON Schema channel into fields.

Ported, as rules, from how Lichtblick's ``parseJsonSchema`` treats a ``jsonschema`` channel: the root must be
an object; each entry of ``properties`` (and only those: ``$ref``, ``$defs``, ``allOf`` are not followed) must
be a boolean, a string (plain or ``contentEncoding: base64``, which is decoded to bytes), a number or an
integer, an object (recursively), an array whose ``items`` is one of those (an array of arrays is rejected),
or a ``oneOf`` of numeric constants (an enum). A message is ``json.loads``-ed and then its base64 fields are
decoded wherever the schema declares them. Anything else makes the viewer skip the whole channel.
"""

from __future__ import annotations

import base64
import binascii
from collections.abc import Callable
from typing import Any

Post = Callable[[dict[str, Any]], dict[str, Any]]


class Unsupported(ValueError):
    """The viewer would refuse this channel; the message says which field and why."""


def parse_json_schema(schema: dict[str, Any], type_name: str) -> tuple[dict[str, list[dict[str, Any]]], Post]:
    """The viewer's datatypes ``{type name: [field definitions]}`` and the post-processor of decoded values."""
    datatypes: dict[str, list[dict[str, Any]]] = {}

    def walk(node: dict[str, Any], name: str, path: tuple[str, ...]) -> Post:
        if node.get("type") != "object":
            raise Unsupported(f'Expected "type": "object" for schema {name}, got {node.get("type")!r}')
        if not isinstance(node.get("properties"), dict):
            raise Unsupported(f"{'.'.join(path) or name}: an object schema without properties")
        fields: list[dict[str, Any]] = []
        steps: list[Post] = []
        for field, sub in node["properties"].items():
            where = ".".join((*path, field))
            if isinstance(sub.get("oneOf"), list):
                if not all(isinstance(alt.get("const"), int | float) for alt in sub["oneOf"]):
                    raise Unsupported(f"Unsupported type for {where}: oneOf alternatives must have number values")
                fields.append({"name": field, "type": "uint32"})
                continue
            kind = sub.get("type")
            if kind == "boolean":
                fields.append({"name": field, "type": "bool"})
            elif kind == "string":
                encoding = sub.get("contentEncoding")
                if encoding is None:
                    fields.append({"name": field, "type": "string"})
                elif encoding == "base64":
                    fields.append({"name": field, "type": "uint8", "isArray": True})
                    steps.append(_base64_step(field, where))
                else:
                    raise Unsupported(f"Unsupported contentEncoding {encoding!r} in {where}")
            elif kind in ("number", "integer"):
                fields.append({"name": field, "type": "float64"})
            elif kind == "object":
                nested = walk(sub, f"{name}.{field}", (*path, field))
                steps.append(_object_step(field, nested))
                fields.append({"name": field, "type": f"{name}.{field}", "isComplex": True})
            elif kind == "array":
                item = sub.get("items")
                if not isinstance(item, dict):
                    raise Unsupported(f"Unsupported type {item!r} for array item {where}")
                item_kind = item.get("type")
                if item_kind in ("boolean", "string", "number", "integer"):
                    if item_kind == "string" and item.get("contentEncoding") is not None:
                        raise Unsupported(f"Unsupported contentEncoding for array item {where}")
                    fields.append({"name": field, "type": item_kind, "isArray": True})
                elif item_kind == "object":
                    nested = walk(item, f"{name}.{field}", (*path, field))
                    steps.append(_array_step(field, nested))
                    fields.append({"name": field, "type": f"{name}.{field}", "isComplex": True, "isArray": True})
                else:
                    raise Unsupported(f"Unsupported type {item_kind!r} for array item {where}")
            else:
                raise Unsupported(f"Unsupported type {kind!r} for {where}")
        datatypes[name] = fields

        def post(value: dict[str, Any]) -> dict[str, Any]:
            for step in steps:
                value = step(value)
            return value

        return post

    return datatypes, walk(schema, type_name, ())


def _base64_step(field: str, where: str) -> Post:
    def step(value: dict[str, Any]) -> dict[str, Any]:
        if isinstance(value.get(field), str):
            try:
                value[field] = base64.b64decode(value[field], validate=True)
            except binascii.Error as exc:
                raise Unsupported(f"Failed to decode base64 data for {where}: {exc}") from None
        return value
    return step


def _object_step(field: str, nested: Post) -> Post:
    def step(value: dict[str, Any]) -> dict[str, Any]:
        if isinstance(value.get(field), dict):
            value[field] = nested(value[field])
        return value
    return step


def _array_step(field: str, nested: Post) -> Post:
    def step(value: dict[str, Any]) -> dict[str, Any]:
        if isinstance(value.get(field), list):
            value[field] = [nested(v) for v in value[field]]
        return value
    return step
