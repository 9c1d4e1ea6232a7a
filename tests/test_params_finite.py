"""Finite by default: every float parameter declared with ``param()`` refuses NaN and infinity (also inside
lists) unless it says ``finite=False``, and every bound holds against NaN."""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass
from typing import Any, ClassVar

import pytest

from swarmbus.config.registry import registry
from swarmbus.contract.errors import SwarmbusError
from swarmbus.contract.params import build_params
from swarmbus.contract.plugin import Plugin, param


@dataclass
class DemoParams:
    gain: float = param(1.0, "a gain", ge=0.0, le=10.0)
    limits_A: list[float] = param([8.0, 8.0], "per-axis limits", ge=0.0)
    points_um: list[list[float]] = param([], "points")
    horizon_s: float = param(math.inf, "how far ahead; inf: for ever", ge=0.0, finite=False)
    count: int = param(3, "a count", ge=1)
    label: str = param("a", "a label")


class Demo(Plugin):
    name: ClassVar[str] = "demo"
    kind: ClassVar[str] = "tool"
    Params: ClassVar[type] = DemoParams


WHERE = "p.toml: key 'nodes.d.params"


def build(**values: Any) -> DemoParams:
    return build_params(Demo, values, WHERE)


@pytest.mark.parametrize("values, fragments", [
    ({"gain": math.nan}, ["nodes.d.params.gain' is nan, not a finite number", ">= 0.0 and <= 10.0"]),
    ({"gain": math.inf}, ["gain' is inf, not a finite number"]),
    ({"gain": -math.inf}, ["gain' is -inf"]),
    ({"limits_A": [math.nan, math.nan]}, ["limits_A' is [nan, nan]: item [0] is nan, not a finite number"]),
    ({"limits_A": [1.0, math.inf]}, ["item [1] is inf"]),
    ({"points_um": [[1.0, 2.0], [3.0, math.nan]]}, ["points_um'", "item [1][1] is nan"]),
    ({"limits_A": [1.0, -2.0]}, ["limits_A' is [1.0, -2.0] (item [1] is -2.0); it must be >= 0.0"]),
    ({"gain": 11.0}, ["gain' is 11.0; it must be >= 0.0 and <= 10.0"]),
    ({"horizon_s": math.nan}, ["horizon_s' is nan; it must be >= 0.0"]),
    ({"horizon_s": -math.inf}, ["horizon_s' is -inf; it must be >= 0.0"]),
    ({"count": 0}, ["count' is 0; it must be >= 1"]),
])
def test_refused_with_file_node_key_and_what_is_allowed(values: dict[str, Any], fragments: list[str]) -> None:
    with pytest.raises(SwarmbusError) as err:
        build(**values)
    for fragment in fragments:
        assert fragment in str(err.value), (fragment, str(err.value))
    assert str(err.value).startswith("p.toml: key 'nodes.d.params.")


def test_finite_false_accepts_infinity_and_finite_values_pass() -> None:
    p = build(horizon_s=math.inf, gain=10.0, limits_A=[0.0, 3.5], points_um=[[1.0, 2.0]], label="nan")
    assert p.horizon_s == math.inf and p.gain == 10.0 and p.limits_A == [0.0, 3.5] and p.label == "nan"


def _nan_like(tp: Any) -> Any | None:
    """A NaN value of the declared type (a float, or a list of floats), or None for other types."""
    if tp is float:
        return math.nan
    if typing.get_origin(tp) in (list, tuple) and typing.get_args(tp)[:1] == (float,):
        return [math.nan, math.nan, math.nan]
    return None


def float_params() -> list[tuple[str, str]]:
    out = []
    for name, info in sorted(registry().plugins.items()):
        hints = typing.get_type_hints(info.cls.Params)
        for f in dataclasses.fields(info.cls.Params):
            if _nan_like(hints[f.name]) is not None and f.metadata.get("finite", True):
                out.append((name, f.name))
    return out


@pytest.mark.parametrize("plugin, key", float_params())
def test_every_installed_float_parameter_refuses_nan_and_inf(plugin: str, key: str) -> None:
    cls = registry().plugins[plugin].cls
    tp = typing.get_type_hints(cls.Params)[key]
    for bad in (_nan_like(tp), math.inf if tp is float else [1.0, math.inf, 1.0]):
        with pytest.raises(SwarmbusError, match=rf"nodes\.x\.params\.{key}' is .*not a finite number"):
            build_params(cls, {key: bad}, where="p.toml: key 'nodes.x.params")


def test_the_issue_cases_are_among_them() -> None:
    found = set(float_params())
    for case in (("coil", "max_current_A"), ("coil", "max_slew_A_s"), ("coil", "field_mT"), ("coil", "watchdog_s"),
                 ("simulator", "watchdog_s"), ("orrt_star", "c_h"), ("rrt_star", "c_h")):
        assert case in found, case
