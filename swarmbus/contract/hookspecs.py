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
def register_world_generators(register: Callable[[str, Callable[[int, tuple[float, float]], Any]], None]) -> None:
    """Register seeded world generators that ``swarmbus world generate --kind KIND`` and the benchmark corpus use.

    Called once when the plugin manager loads. ``register(kind, generate)`` takes a function
    ``generate(seed, size_um)`` that returns a :class:`swarmbus.config.world.World` of ``size_um = (W, H)``
    micrometres; the same seed and size must give the same world, and every generated world must be
    connected for a swarm of 200 um with c_h = 1.75 (a 350 um wide disc passes everywhere).
    """


@hookspec
def register_topics(register: Callable[[str, type[Any]], None]) -> None:
    """Register message types for topics beyond the builtin ones.

    Called once when the plugin manager loads. ``register(topic, struct_type)`` with a ``msgspec.Struct``
    subclass deriving from :class:`swarmbus.contract.messages.Header`; its JSON Schema is registered in recordings.
    """
