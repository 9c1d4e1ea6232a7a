"""The plugin contract: every hook a swarmbus plugin distribution may implement.

A distribution names a module in the ``swarmbus`` entry-point group; that module implements one or more of
the hooks below with ``@swarmbus.hookimpl``. Builtin plugins are registered the same way, so nothing builtin
is special. A function marked ``@hookimpl`` whose name is not a hook here is refused at load time.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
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


@dataclass
class FittedPlant:
    """What a fitter identified from a recording (see :func:`register_fitters`).

    ``values`` and ``stderr`` hold each identified parameter with its standard error (units in the names);
    ``prediction`` the prediction errors on the held-out part of the recording (``*_rms_um``, and
    ``horizon_s``); ``nodes`` the parameter tables the twin sets, ``{node name: {param: value}}``, written as
    ``[nodes.<name>.params]`` into the twin profile that extends the base; ``notes`` sentences for the user;
    ``twin_stderr`` the standard errors of those twin parameters that are not an identified value as it is
    (one mapped from the values, written beside it instead of the value's own error).
    """

    values: dict[str, float]
    stderr: dict[str, float]
    prediction: dict[str, float]
    nodes: dict[str, dict[str, Any]]
    notes: list[str] = field(default_factory=list)
    twin_stderr: dict[str, float] = field(default_factory=dict)


@hookspec
def register_fitters(register: Callable[[str, Callable[..., FittedPlant]], None]) -> None:
    """Register plant identifiers for ``swarmbus fit RUN.mcap --base P.toml --out TWIN.toml``.

    Called when ``swarmbus fit`` starts. ``register(actuator, fitter)`` names the actuator plugin whose
    plant the fitter identifies (the base profile's actuator node picks it, e.g. ``"simulator"``) and a
    callable ``fitter(commands, swarm, base_nodes, options) -> FittedPlant``:

    - ``commands``: the recording's ``command`` topic as numpy arrays ``t_s``, ``alpha_rad``, ``gamma_rad``,
      ``enabled``; ``swarm``: its ``swarm`` topic as ``t_s``, ``x_um``, ``y_um``, ``heading_rad``, ``lost``
      (stamps in seconds; nothing else of the recording, so a coil rig's recording without truth works);
    - ``base_nodes``: the base profile's merged ``[nodes]`` table (the fitter reads the known structure, such
      as gamma_m, from it and names the nodes to set);
    - ``options``: ``holdout`` (fraction held out at the end) and ``horizon_s`` (prediction horizon), and
      ``progress``, a callable the fitter may tell each stage of a long fit as it starts (a short phrase, shown
      while it runs).

    A recording the fitter cannot use (too little excitation) raises :class:`swarmbus.contract.errors.
    SwarmbusError` with a sentence saying what is missing and what to record instead.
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
