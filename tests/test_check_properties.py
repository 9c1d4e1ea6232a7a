"""Property tests of the profile boundary: generated profiles, valid and broken (wrong types, NaN and infinity,
unknown keys, bad extends, bad worlds), either pass the loader and ``swarmbus check`` or are refused with a
:class:`SwarmbusError` that names a file; never another exception, never a hang.

The runs are bounded (``max_examples``, a generous per-example deadline that only a hang exceeds) and
derandomized, so the suite stays fast and gives the same examples every time."""

from __future__ import annotations

import math
import tempfile
from datetime import timedelta
from pathlib import Path
from typing import Any

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from swarmbus.config.checks import check_profile
from swarmbus.config.profile import load_profile
from swarmbus.contract.errors import SwarmbusError

BOUNDED = settings(max_examples=60, deadline=timedelta(seconds=60), derandomize=True, database=None,
                   suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def toml_value(v: Any) -> str:
    """A TOML literal of a Python value (inline tables for nested tables)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return toml_string(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return "{" + ", ".join(f"{toml_string(str(k))} = {toml_value(x)}" for k, x in v.items()) + "}"


def toml_string(text: str) -> str:
    """A TOML basic string: quotes, backslashes and control characters escaped, everything else as it is."""
    out = []
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F or 0xD800 <= ord(ch) <= 0xDFFF:
            out.append(f"\\u{ord(ch) if ord(ch) < 0xD800 else 0xFFFD:04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def toml_text(table: dict[str, Any]) -> str:
    return "".join(f"{toml_string(str(k))} = {toml_value(v)}\n" for k, v in table.items())


NASTY_FLOATS = st.sampled_from([math.nan, math.inf, -math.inf, -1.0, 0.0, 1e-300, 1e300, 1e12])
NUMBERS = st.one_of(st.integers(-10, 10**6), st.floats(allow_nan=True, allow_infinity=True), NASTY_FLOATS)
WORDS = st.one_of(st.sampled_from(["", "a/b/**", "five", "@sys", "x y", "sim", "open", "maze-default", "coil",
                                   "restart", "stop", "wall", "zstd", "{rig}", "runs/{nope}.mcap", "$*"]),
                  st.text(max_size=8))
SCALARS = st.one_of(NUMBERS, WORDS, st.booleans())
VALUES = st.recursive(SCALARS, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                         st.dictionaries(WORDS, inner, max_size=3)), max_leaves=8)

#: Where a broken value may go: (table path, key); the base profile below has every table.
SLOTS = [((), "rig"), ((), "seed"), ((), "description"), (("clock",), "mode"), (("clock",), "step_s"),
         (("clock",), "node_timeout_s"), (("clock",), "duration_s"), (("policy",), "on_crash"),
         (("policy",), "max_restarts"), (("policy",), "backoff_s"), (("record",), "path"), (("record",), "enabled"),
         (("record",), "chunk_size"), (("record",), "compression"), (("world",), "name"), (("world",), "start_um"),
         (("nodes", "sim"), "rate_hz"), (("nodes", "sim"), "latency_s"), (("nodes", "sim"), "nice"),
         (("nodes", "sim"), "host"), (("nodes", "sim"), "enabled"), (("nodes", "sim"), "plugin"),
         (("nodes", "sim", "params"), "watchdog_s"), (("nodes", "sim", "params"), "start_um"),
         (("nodes", "sim", "params"), "n_targets"), (("nodes", "sim", "params"), "drift_um_s"),
         (("nodes", "sim", "params"), "swarm_length_um"), (("nodes", "coil", "params"), "max_current_A"),
         (("nodes", "coil", "params"), "max_slew_A_s"), (("nodes", "coil", "params"), "field_mT"),
         (("nodes", "coil", "params"), "watchdog_s"), (("nodes", "planner", "params"), "c_h"),
         (("nodes", "planner", "params"), "K"), (("zenoh",), "mode"), ((), "nodes"), ((), "clock"),
         (("nodes",), "planner")]


def base_profile() -> dict[str, Any]:
    return {"rig": "prop", "seed": 1, "clock": {"mode": "sim", "step_s": 0.1, "duration_s": 1.0},
            "policy": {"on_crash": "stop"}, "record": {"enabled": False}, "world": {"name": "open"},
            "nodes": {"sim": {"plugin": "simulator", "params": {"n_targets": 1, "camera_fps": 0.0}},
                      "det": {"plugin": "truth"},
                      "coil": {"plugin": "coil", "params": {"max_current_A": [8.0, 8.0, 8.0]}},
                      "planner": {"plugin": "visgraph", "params": {"c_h": 1.0}}},
            "zenoh": {}}


def put(table: dict[str, Any], path: tuple[str, ...], key: str, value: Any) -> None:
    for part in path:
        nxt = table.get(part)
        if not isinstance(nxt, dict):
            nxt = table[part] = {}
        table = nxt
    table[key] = value


@st.composite
def profiles(draw: st.DrawFn) -> dict[str, Any]:
    """A base profile with a few slots overwritten by generated values and perhaps an unknown key."""
    data = base_profile()
    for _ in range(draw(st.integers(0, 3))):
        path, key = draw(st.sampled_from(SLOTS))
        put(data, path, key, draw(VALUES))
    if draw(st.integers(0, 4)) == 0:
        path, _ = draw(st.sampled_from(SLOTS))
        put(data, path, draw(WORDS) or "x", draw(SCALARS))
    return data


COORD = st.one_of(st.floats(-100, 1200), NASTY_FLOATS, st.integers(-5, 1200))


@st.composite
def worlds(draw: st.DrawFn) -> dict[str, Any]:
    """World tables: sizes, rectangles, polygons, starts and targets, any of them broken."""
    size = draw(st.one_of(st.just([1000.0, 1000.0]), st.lists(st.floats(400, 3000), min_size=2, max_size=2),
                          st.lists(st.one_of(st.floats(50, 3000), NASTY_FLOATS), min_size=0, max_size=3), VALUES))
    walls: list[Any] = []
    for _ in range(draw(st.integers(0, 3))):
        kind = draw(st.sampled_from(["rect", "polygon", "both", "junk"]))
        if kind == "rect":
            walls.append({"rect": draw(st.lists(COORD, min_size=3, max_size=5))})
        elif kind == "polygon":
            walls.append({"polygon": draw(st.lists(st.lists(COORD, min_size=1, max_size=3), max_size=5))})
        elif kind == "both":
            walls.append({"rect": [1, 1, 2, 2], "polygon": [[1, 1], [2, 1], [2, 2]]})
        else:
            walls.append(draw(VALUES))
    world: dict[str, Any] = {"size_um": size, "walls": walls}
    if draw(st.booleans()):
        world["start_um"] = draw(st.lists(COORD, min_size=1, max_size=3))
    if draw(st.booleans()):
        world["targets_um"] = draw(st.lists(st.lists(COORD, min_size=2, max_size=2), max_size=2))
    if draw(st.integers(0, 4)) == 0:
        world[draw(WORDS) or "x"] = draw(SCALARS)
    return world


EXTENDS = st.sampled_from(["missing.toml", "folder", "binary.toml", "self.toml", "base.toml", "cycle-a.toml",
                           "not-toml.toml", 5, ["base.toml", 3], [], ["base.toml", "base.toml"]])


def assert_clear_or_passes(folder: Path, profile: Path) -> None:
    try:
        prof = load_profile(profile)
        check_profile(prof)
    except SwarmbusError as exc:
        text = str(exc)
        assert text and "\n" not in text.strip(), text
        assert str(folder) in text or profile.name in text or "--record" in text, text


@BOUNDED
@given(profiles())
def test_generated_profiles_pass_or_are_refused_clearly(data: dict[str, Any]) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        profile = folder / "p.toml"
        profile.write_text(toml_text(data))
        assert_clear_or_passes(folder, profile)


@BOUNDED
@given(worlds(), st.one_of(st.none(), st.lists(COORD, min_size=2, max_size=2)))
def test_generated_worlds_pass_or_are_refused_clearly(world: dict[str, Any], start: list[Any] | None) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        (folder / "w.toml").write_text(toml_text(world))
        data = base_profile()
        data["world"] = {"file": "w.toml"} if start is None else {"file": "w.toml", "start_um": start}
        profile = folder / "p.toml"
        profile.write_text(toml_text(data))
        assert_clear_or_passes(folder, profile)


@BOUNDED
@given(EXTENDS, profiles())
def test_generated_extends_pass_or_are_refused_clearly(extends: Any, data: dict[str, Any]) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        (folder / "base.toml").write_text(toml_text(base_profile()))
        (folder / "folder").mkdir()
        (folder / "binary.toml").write_bytes(bytes(range(256)))
        (folder / "not-toml.toml").write_text("rig = \n[[")
        (folder / "cycle-a.toml").write_text('extends = "cycle-b.toml"\n')
        (folder / "cycle-b.toml").write_text('extends = "cycle-a.toml"\n')
        (folder / "self.toml").write_text('extends = "self.toml"\n')
        profile = folder / "p.toml"
        profile.write_text(f"extends = {toml_value(extends)}\n" + toml_text(data))
        assert_clear_or_passes(folder, profile)


def test_the_base_profile_itself_passes(tmp_path: Path) -> None:
    """The generators start from a valid profile, so a refusal always comes from what they broke."""
    profile = tmp_path / "p.toml"
    profile.write_text(toml_text(base_profile()))
    result = check_profile(load_profile(profile))
    assert result.world is not None and result.world.name == "open"
