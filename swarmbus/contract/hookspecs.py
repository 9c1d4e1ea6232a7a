"""The plugin contract: every hook a swarmbus plugin distribution may implement.

A distribution names a module in the ``swarmbus`` entry-point group; that module implements one or more of
the hooks below with ``@swarmbus.hookimpl``. Builtin plugins are registered the same way, so nothing builtin
is special. A function marked ``@hookimpl`` whose name is not a hook here is refused at load time.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import pluggy

if TYPE_CHECKING:
    from swarmbus.contract.plugin import Plugin

hookspec = pluggy.HookspecMarker("swarmbus")
hookimpl = pluggy.HookimplMarker("swarmbus")


@hookspec
def register_plugins(register: Callable[[type[Plugin]], None]) -> None:
    """Register node plugins (planners, controllers, detectors, actuators, ...).

    Called once when the plugin manager loads. Call ``register(cls)`` for every :class:`swarmbus.Plugin`
    subclass the distribution provides; ``cls.name`` must be unique across all installed distributions.
    """


@hookspec
def register_worlds(register: Callable[[str, Callable[[], Any]], None]) -> None:
    """Register named worlds (micromazes) that profiles can use as ``[world] name = "..."``.

    Called once when the plugin manager loads. ``register(name, factory)`` takes a zero-argument factory
    that builds a :class:`swarmbus.config.world.World`, so worlds are only built when a profile asks for them.
    """


@hookspec
def register_topics(register: Callable[[str, type[Any]], None]) -> None:
    """Register message types for topics beyond the builtin ones.

    Called once when the plugin manager loads. ``register(topic, struct_type)`` with a ``msgspec.Struct``
    subclass deriving from :class:`swarmbus.contract.messages.Header`; its JSON Schema is registered in recordings.
    """


@hookspec
def register_metrics(register: Callable[[str, Callable[[Any, dict[str, float | None]], Any]], None]) -> None:
    """Register extra metrics that ``swarmbus report`` and ``swarmbus compare`` compute for every recording.

    Called once when the plugin manager loads. ``register(group, fn)``: after the builtin metrics of a
    recording are computed, ``fn(recording, metrics)`` is called with the
    :class:`swarmbus.record.mcap_file.Recording` (its messages, as decoded JSON, and its metadata, which
    holds the resolved profile) and the builtin metrics so far (key to value, None where unavailable). It
    returns an iterable of ``(key, label, value, unit)`` tuples, shown under ``group``; a value may be None.
    It may raise :class:`LookupError` with a one-line reason when the recording lacks what it needs (the
    reason is listed among the report's problems; the other metrics are unaffected). Use it for metrics
    that need a plugin's algorithm, such as a bound computed from the simulator's truth.
    """
