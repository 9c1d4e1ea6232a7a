"""Field names of Foxglove's well-known message types, read from the protobuf descriptors foxglove-sdk ships.

foxglove-sdk's ``foxglove.messages.X.get_schema()`` gives each type's FileDescriptorSet; a few lines of
protobuf wire decoding turn it into ``{type: {field: nested type or None}}``, so a test can check that the JSON
swarmbus writes under ``foxglove.X`` uses Foxglove's field names and nesting (the JSON encoding of a Foxglove
schema uses the protobuf field names).
"""

from __future__ import annotations

from collections.abc import Iterator


def _varint(buf: bytes, i: int) -> tuple[int, int]:
    shift = value = 0
    while True:
        b = buf[i]
        i += 1
        value |= (b & 0x7F) << shift
        shift += 7
        if not b & 0x80:
            return value, i


def _fields(buf: bytes) -> Iterator[tuple[int, int | bytes]]:
    i = 0
    while i < len(buf):
        key, i = _varint(buf, i)
        number, wire = key >> 3, key & 7
        if wire == 0:
            value, i = _varint(buf, i)
            yield number, value
        elif wire == 2:
            length, i = _varint(buf, i)
            yield number, buf[i:i + length]
            i += length
        elif wire == 1:
            i += 8
        elif wire == 5:
            i += 4
        else:
            raise ValueError(f"unsupported protobuf wire type {wire}")


def message_fields(descriptor_set: bytes) -> dict[str, dict[str, str | None]]:
    """``{"foxglove.Type": {field name: "foxglove.Nested" for message fields, else None}}``."""
    out: dict[str, dict[str, str | None]] = {}
    for number, file in _fields(descriptor_set):
        if number != 1:
            continue
        assert isinstance(file, bytes)
        package = next((v.decode() for n, v in _fields(file) if n == 2 and isinstance(v, bytes)), "")
        for n, message in _fields(file):
            if n != 4 or not isinstance(message, bytes):
                continue
            name, fields = "", {}
            for k, v in _fields(message):
                if k == 1 and isinstance(v, bytes):
                    name = v.decode()
                elif k == 2 and isinstance(v, bytes):
                    attrs = dict(_fields(v))
                    type_name = attrs.get(6)
                    fields[bytes(attrs[1]).decode()] = (bytes(type_name).decode().lstrip(".")
                                                        if attrs.get(5) == 11 and type_name else None)
            out[f"{package}.{name}"] = fields
    return out


def foxglove_fields(type_name: str) -> dict[str, dict[str, str | None]]:
    """Every message type in the descriptor set of ``foxglove.<type_name>``, as :func:`message_fields` gives."""
    import foxglove.messages

    return message_fields(getattr(foxglove.messages, type_name).get_schema().data)
