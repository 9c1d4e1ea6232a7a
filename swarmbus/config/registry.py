"""Loads every installed plugin distribution through pluggy and indexes what they register."""

from __future__ import annotations

import dataclasses
import functools
import json
import typing
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import pluggy

from swarmbus.contract import hookspecs
from swarmbus.contract.errors import SwarmbusError, unknown_name_message
from swarmbus.contract.messages import TOPICS, json_schema, schema_name
from swarmbus.contract.plugin import KINDS, Plugin

ENTRY_POINT_GROUP = "swarmbus"


@dataclass(frozen=True)
class ParamInfo:
    """One declared parameter of a plugin, for listings and error messages."""

    name: str
    type: str
    default: Any
    doc: str
    ge: float | None = None
    le: float | None = None
    choices: tuple[Any, ...] | None = None


@dataclass(frozen=True)
class PluginInfo:
    """A registered plugin class with the distribution that provides it."""

    cls: type[Plugin]
    distribution: str
    version: str
    #: The entry point that registered it; a node process loads only this one.
    entry_point: str = ""

    @property
    def name(self) -> str:
        return self.cls.name

    @property
    def kind(self) -> str:
        return self.cls.kind

    @property
    def doc(self) -> str:
        return (self.cls.__doc__ or "").strip().split("\n\n")[0].replace("\n", " ")

    def params(self) -> list[ParamInfo]:
        hints = typing.get_type_hints(self.cls.Params)
        out = []
        for f in dataclasses.fields(self.cls.Params):
            if f.default is not dataclasses.MISSING:
                default = f.default
            elif f.default_factory is not dataclasses.MISSING:
                default = f.default_factory()
            else:
                default = None
            meta = f.metadata
            out.append(ParamInfo(f.name, _type_name(hints.get(f.name, Any)), default, meta.get("doc", ""),
                                 meta.get("ge"), meta.get("le"), meta.get("choices")))
        return out


def _type_name(tp: Any) -> str:
    return tp.__name__ if isinstance(tp, type) else str(tp).replace("typing.", "")


class Registry:
    """Everything the installed distributions registered: plugins, worlds and topic types."""

    def __init__(self, pm: pluggy.PluginManager) -> None:
        self.pm = pm
        self.plugins: dict[str, PluginInfo] = {}
        self.worlds: dict[str, Callable[[], Any]] = {}
        self.topics: dict[str, type] = {}
        #: Seeded world generators by kind: ``generate(seed, (W, H))`` -> World.
        self.world_generators: dict[str, Callable[[int, tuple[float, float]], Any]] = {}
        #: ``(group, fn)`` pairs of the ``register_metrics`` hook, in registration order.
        self.metrics: list[tuple[str, Callable[..., Any]]] = []
        dists = {id(mod): (d.project_name, d.version) for mod, d in pm.list_plugin_distinfo()}
        for hook, adder_for in (("register_plugins", self._plugin_adder), ("register_worlds", self._world_adder),
                                ("register_topics", self._topic_adder),
                                ("register_world_generators", self._generator_adder),
                                ("register_metrics", self._metric_adder)):
            for impl in getattr(pm.hook, hook).get_hookimpls():
                dist_name, dist_version = dists.get(id(impl.plugin), (impl.plugin_name, "0"))
                impl.function(register=adder_for(dist_name, dist_version, impl.plugin_name))

    def _plugin_adder(self, dist_name: str, dist_version: str, entry_point: str) -> Callable[[type[Plugin]], None]:
        def add_plugin(cls: type[Plugin]) -> None:
            if not (isinstance(cls, type) and issubclass(cls, Plugin)):
                raise SwarmbusError(f"Distribution {dist_name} registered {cls!r}, which is not a swarmbus.Plugin.")
            if cls.kind not in KINDS:
                raise SwarmbusError(f"Plugin {cls.name!r} from {dist_name} has kind {cls.kind!r}; "
                                    f"allowed kinds: {', '.join(KINDS)}.")
            if cls.name in self.plugins:
                other = self.plugins[cls.name].distribution
                raise SwarmbusError(f"Plugin name {cls.name!r} is registered twice: by {other} and by {dist_name}.")
            self.plugins[cls.name] = PluginInfo(cls, dist_name, dist_version, entry_point)

        return add_plugin

    def _world_adder(self, dist_name: str, dist_version: str, entry_point: str) -> Callable[[str, Callable[[], Any]], None]:
        return self.worlds.__setitem__

    def _generator_adder(self, dist_name: str, dist_version: str,
                         entry_point: str) -> Callable[[str, Callable[[int, tuple[float, float]], Any]], None]:
        return self.world_generators.__setitem__

    def _topic_adder(self, dist_name: str, dist_version: str, entry_point: str) -> Callable[[str, type], None]:
        return self.topics.__setitem__

    def _metric_adder(self, dist_name: str, dist_version: str, entry_point: str) -> Callable[[str, Callable], None]:
        return lambda group, fn: self.metrics.append((group, fn))

    def plugin_versions(self) -> dict[str, str]:
        """Every installed plugin as ``{name: "distribution version"}``."""
        return {name: f"{info.distribution} {info.version}" for name, info in sorted(self.plugins.items())}

    def topic_schemas(self) -> dict[str, list[str]]:
        """``{topic: [schema name, JSON Schema text]}`` of every known topic, for the recorder."""
        types = {**TOPICS, **self.topics}
        return {t: [schema_name(tp, t), json.dumps(json_schema(tp))] for t, tp in types.items()}

    def plugin(self, name: str) -> PluginInfo:
        """The plugin called ``name``, or an error with a suggestion and the list of known plugins."""
        try:
            return self.plugins[name]
        except KeyError:
            raise SwarmbusError(unknown_name_message("plugin", name, sorted(self.plugins))) from None


@functools.cache
def registry(only: tuple[str, ...] | None = None) -> Registry:
    """The process-wide registry, loaded from the ``swarmbus`` entry-point group on first use.

    ``only`` names the entry points to load (a node process needs its own plugin's and the worlds'), which
    keeps node start-up from importing every installed plugin.
    """
    pm = pluggy.PluginManager(ENTRY_POINT_GROUP)
    pm.add_hookspecs(hookspecs)
    try:
        for name in only or (None,):
            pm.load_setuptools_entrypoints(ENTRY_POINT_GROUP, name=name)
    except Exception as exc:
        raise SwarmbusError(f"A plugin distribution in the {ENTRY_POINT_GROUP!r} entry-point group failed to "
                            f"load: {type(exc).__name__}: {exc}. Run with --debug for the traceback.") from exc
    try:
        pm.check_pending()
    except pluggy.PluginValidationError as exc:
        raise SwarmbusError(f"{exc}. Hooks a plugin may implement: "
                            f"{', '.join(n for n in dir(hookspecs) if n.startswith('register_'))}.") from exc
    return Registry(pm)
