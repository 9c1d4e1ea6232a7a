"""Profiles: TOML files that say which nodes run with which parameters, on which host, with which clock.

``extends = "base.toml"`` (or a list) deep-merges base files first, paths relative to the file naming them;
cycles are refused. A ``[world]`` that names its source (``name``, ``file`` or ``image``) replaces the base's
``[world]`` as a whole, so an A/B pair may differ in its maze. Every error names the file, the key path and what is allowed.
"""

from __future__ import annotations

import difflib
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from swarmbus.contract.errors import SwarmbusError, unknown_name_message
from swarmbus.contract.params import build_params

TOP_KEYS = {"extends", "rig", "seed", "description", "clock", "world", "zenoh", "nodes", "hosts", "policy",
            "record", "study"}
NODE_KEYS = {"plugin", "params", "rate_hz", "host", "enabled", "nice", "latency_s"}
CLOCK_KEYS = {"mode", "step_s", "node_timeout_s", "duration_s"}
POLICY_KEYS = {"on_crash", "max_restarts", "backoff_s"}
RECORD_KEYS = {"path", "enabled", "chunk_size", "compression", "plugin"}
HOST_KEYS = {"zenoh", "description", "record", "preflight", "preflight_wait_s", "max_clock_offset_ms"}
#: A rig, node or host name becomes one chunk of a Zenoh key (``swarmbus/<rig>/@sys/alive/<host>/<node>``) and
#: part of file names, so it is a plain word: no '/', no wildcard, no '@', '$', '#', '?' or space.
NAME_PATTERN = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.\-]*")
NAME_RULE = ("a single Zenoh key chunk: letters, digits, '_', '-' and '.', not starting with '.' or '-' "
             "(no '/', '*', '@', '$', '#', '?' or spaces)")
#: Largest node rate: beyond it a wall-clock node only spins; the sim clock's step bounds the rate anyway.
MAX_RATE_HZ = 10_000.0
#: Longest sim clock step (an hour): nanosecond stamps of a step must stay exact integers.
MAX_STEP_S = 3600.0
#: The keys of [world] that say where the world comes from; a profile that gives one replaces the base's table.
WORLD_SOURCE_KEYS = {"name", "file", "image"}
#: The node name of the run's recorder, which the host starts itself.
RESERVED_NODE_NAMES = ("recorder",)


@dataclass
class NodeSpec:
    """One ``[nodes.NAME]`` table, validated."""

    name: str
    plugin: str
    params: dict[str, Any]
    rate_hz: float | None
    host: str
    #: Scheduling niceness of the node's process (higher yields the CPU to the others; < 0 needs root).
    nice: int = 0
    #: Sim clock only: simulated time the node's work takes; what a tick makes is published this much later.
    latency_s: float = 0.0


@dataclass
class Profile:
    """A resolved profile: every ``extends`` merged, every key checked."""

    path: Path
    data: dict[str, Any]
    nodes: dict[str, NodeSpec] = field(default_factory=dict)

    @property
    def rig(self) -> str:
        return self.data.get("rig", "default")

    @property
    def seed(self) -> int:
        return int(self.data.get("seed", 0))

    @property
    def clock(self) -> dict[str, Any]:
        return {"mode": "wall", "step_s": 0.1, "node_timeout_s": 30.0, **self.data.get("clock", {})}

    @property
    def policy(self) -> dict[str, Any]:
        return {"on_crash": "stop", "max_restarts": 3, "backoff_s": 0.5, **self.data.get("policy", {})}

    @property
    def base_dir(self) -> Path:
        return self.path.parent

    @property
    def hosts(self) -> dict[str, dict[str, Any]]:
        """The ``[hosts.NAME]`` tables (empty for a profile that runs on one machine)."""
        return self.data.get("hosts", {})

    def host_table(self, host: str | None) -> dict[str, Any]:
        """One host's ``[hosts.NAME]`` table; empty for ``None`` (every node here) or an undefined host."""
        return self.hosts.get(host or "", {})

    @property
    def zenoh(self) -> dict[str, Any]:
        """The profile's ``[zenoh]`` table, passed through to every hub's Zenoh config."""
        return self.data.get("zenoh", {})

    @property
    def record(self) -> dict[str, Any]:
        """The ``[record]`` table: where and how the run is recorded."""
        return self.data.get("record", {})

    def nodes_on(self, host: str | None) -> list[NodeSpec]:
        """The nodes a host runs; every node when ``host`` is None."""
        return [n for n in self.nodes.values() if host is None or n.host == host]

    def world(self) -> Any:
        from swarmbus.config.world_source import resolve_world

        if "world" not in self.data:
            return None
        return resolve_world(self.data["world"], self._world_dir(), where=f"{self.path}: [world]")

    def _world_dir(self) -> Path:
        return Path(self.data.get("_world_dir", self.base_dir))


def deep_merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over`` merged into ``base``: tables merge key by key, everything else is replaced.

    One exception: a node whose ``plugin`` ``over`` changes starts from no ``params`` (the base's params
    belong to the old plugin), so a child profile swaps a node's plugin with ``plugin = "..."`` alone. A base
    node that names no plugin keeps its params (they are meant for whichever plugin a child picks)."""
    out = dict(base)
    if isinstance(out.get("nodes"), dict) and isinstance(over.get("nodes"), dict):
        out["nodes"] = {name: _for_plugin(node, over["nodes"].get(name)) for name, node in out["nodes"].items()}
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def _for_plugin(node: Any, over: Any) -> Any:
    """A base node table without its ``params`` when it names a plugin and ``over`` names another (a base
    that names no plugin holds params shared by whatever plugin its children pick, and keeps them)."""
    if isinstance(node, dict) and isinstance(over, dict) and "plugin" in over and "plugin" in node and \
            over["plugin"] != node["plugin"]:
        return {k: v for k, v in node.items() if k != "params"}
    return node


def _read_toml(path: Path, named_by: str | None) -> dict[str, Any]:
    by = f" (named by {named_by})" if named_by else ""
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise SwarmbusError(f"{path}: profile file not found{by}.") from None
    except IsADirectoryError:
        raise SwarmbusError(f"{path}: is a directory, not a profile file{by}.") from None
    except PermissionError:
        raise SwarmbusError(f"{path}: cannot be read by this user (permission denied){by}.") from None
    except UnicodeDecodeError:
        raise SwarmbusError(f"{path}: not a text file{by}; a profile is TOML text (UTF-8).") from None
    except tomllib.TOMLDecodeError as exc:
        raise SwarmbusError(f"{path}: not valid TOML{by}: {exc}. Fix the syntax at that line.") from None


def load_raw(path: Path, chain: tuple[Path, ...] = (), named_by: str | None = None) -> dict[str, Any]:
    """The profile's table with its ``extends`` chain merged (bases first)."""
    path = path.resolve()
    if path in chain:
        cycle = " -> ".join(str(p) for p in (*chain, path))
        raise SwarmbusError(f"{chain[-1]}: key 'extends' makes a cycle: {cycle}. A profile may not extend itself.")
    data = _read_toml(path, named_by)
    extends = data.pop("extends", [])
    if isinstance(extends, str):
        extends = [extends]
    if not (isinstance(extends, list) and all(isinstance(e, str) for e in extends)):
        raise SwarmbusError(f"{path}: key 'extends' must be a file name or a list of file names.")
    merged: dict[str, Any] = {}
    for base in extends:
        merged = deep_merge(merged, load_raw(path.parent / base, (*chain, path), named_by=f"{path}: extends"))
    if "world" in data and (not isinstance(data["world"], dict) or WORLD_SOURCE_KEYS & set(data["world"])):
        merged.pop("world", None)  # a world named anew replaces the base's [world] (start, scale) as a whole
        data["_world_dir"] = str(path.parent)  # a world file is relative to the profile that names it
    return deep_merge(merged, data)


def load_profile(path: str | Path, overrides: dict[str, Any] | None = None) -> Profile:
    """Load, merge and validate a profile; ``overrides`` (a nested table) is merged last."""
    path = Path(path)
    data = load_raw(path)
    if overrides:
        data = deep_merge(data, overrides)
    return validate(path, data)


def validate(path: Path, data: dict[str, Any]) -> Profile:
    """Check every key of a merged profile, plugin names and parameters included."""
    from swarmbus.config.registry import registry

    where = str(path)
    _check_keys(where, "", data, TOP_KEYS | {"_world_dir"})
    _check_name(where, "rig", data.get("rig", "default"))
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SwarmbusError(f"{where}: key 'seed' is {seed!r}; it must be a whole number >= 0 (every random draw of "
                            f"the run derives from it).")
    _check_type(where, "description", data.get("description", ""), str)
    clock = data.get("clock", {})
    _check_keys(where, "clock", clock, CLOCK_KEYS)
    if clock.get("mode", "wall") not in ("wall", "sim"):
        raise SwarmbusError(f"{where}: key 'clock.mode' is {clock['mode']!r}; allowed: 'wall' (rigs) or 'sim' "
                            f"(studies, as fast as the nodes allow).")
    for key in ("step_s", "node_timeout_s", "duration_s"):
        if key in clock:
            top = MAX_STEP_S if key == "step_s" else None
            _check_number(where, f"clock.{key}", clock[key], gt=0.0, le=top, what="a number of seconds")
    policy = data.get("policy", {})
    _check_keys(where, "policy", policy, POLICY_KEYS)
    if policy.get("on_crash", "stop") not in ("stop", "restart"):
        raise SwarmbusError(f"{where}: key 'policy.on_crash' is {policy['on_crash']!r}; allowed: 'stop' (stop "
                            f"every node) or 'restart' (restart the crashed node with backoff).")
    restarts = policy.get("max_restarts", 3)
    if isinstance(restarts, bool) or not isinstance(restarts, int) or restarts < 0:
        raise SwarmbusError(f"{where}: key 'policy.max_restarts' is {restarts!r}; it must be a whole number >= 0 "
                            f"(restarts of one node before the run stops).")
    if "backoff_s" in policy:
        _check_number(where, "policy.backoff_s", policy["backoff_s"], ge=0.0, le=MAX_STEP_S,
                      what="a number of seconds (the first restart's delay; it doubles with each restart)")
    _check_record_table(where, data.get("record", {}))
    _check_type(where, "zenoh", data.get("zenoh", {}), dict)
    nodes = data.get("nodes", {})
    _check_type(where, "nodes", nodes, dict)
    if not nodes:
        raise SwarmbusError(f"{where}: the profile defines no nodes; add at least one [nodes.NAME] table "
                            f"with plugin = \"...\".")
    reg = registry()
    profile = Profile(path=path, data=data)
    for name, spec in nodes.items():
        key = f"nodes.{name}"
        _check_name(where, key, name, what="node name")
        if name in RESERVED_NODE_NAMES:
            raise SwarmbusError(f"{where}: key '{key}': the node name {name!r} is reserved for the run's recorder, "
                                f"which the host starts itself (configure it in [record]); name this node otherwise.")
        _check_type(where, key, spec, dict)
        _check_keys(where, key, spec, NODE_KEYS)
        if not isinstance(spec.get("enabled", True), bool):
            raise SwarmbusError(f"{where}: key '{key}.enabled' must be true or false, not {spec['enabled']!r}.")
        if not spec.get("enabled", True):
            continue
        if "plugin" not in spec:
            raise SwarmbusError(f"{where}: key '{key}.plugin' is missing; name the plugin this node runs "
                                f"(`swarmbus plugins` lists them).")
        _check_type(where, f"{key}.plugin", spec["plugin"], str)
        if spec["plugin"] not in reg.plugins:
            raise SwarmbusError(f"{where}: key '{key}.plugin': "
                                + unknown_name_message("plugin", spec["plugin"], sorted(reg.plugins)))
        cls = reg.plugins[spec["plugin"]].cls
        params = spec.get("params", {})
        _check_type(where, f"{key}.params", params, dict)
        build_params(cls, params, where=f"{where}: key '{key}.params")
        rate = spec.get("rate_hz")
        if rate is not None:
            _check_number(where, f"{key}.rate_hz", rate, ge=0.0, le=MAX_RATE_HZ,
                          what="a rate in Hz (0: react to messages only)")
        host = spec.get("host", "local")
        _check_name(where, f"{key}.host", host, what="host name")
        nice = spec.get("nice", 0)
        if isinstance(nice, bool) or not (isinstance(nice, int) and -20 <= nice <= 19):
            raise SwarmbusError(f"{where}: key '{key}.nice' must be an integer from -20 to 19 (a planner that may "
                                f"hog a core runs well at 10; below 0 needs root).")
        latency = _latency_s(where, key, spec.get("latency_s", 0.0), profile.clock)
        profile.nodes[name] = NodeSpec(name, spec["plugin"], params, None if rate is None else float(rate), host,
                                       nice, latency)
    hosts = data.get("hosts", {})
    _check_type(where, "hosts", hosts, dict)
    for name, table in hosts.items():
        _check_name(where, f"hosts.{name}", name, what="host name")
        _check_hosts_table(where, name, table)
    for n in profile.nodes.values():
        if hosts and n.host != "local" and n.host not in hosts:
            raise SwarmbusError(f"{where}: key 'nodes.{n.name}.host' is {n.host!r}, which no [hosts.NAME] table "
                                f"defines; defined hosts: {', '.join(sorted(hosts))}.")
    return profile


def _latency_s(where: str, key: str, value: Any, clock: dict[str, Any]) -> float:
    """A node's ``latency_s``: under the sim clock a whole number of steps, so that it can publish at a step."""
    step_s = float(clock["step_s"])
    number = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value >= 0
    if number and clock["mode"] == "wall":
        return float(value)  # ignored by the wall clock (the host says so), but kept as written
    if not number or abs(value / step_s - round(value / step_s)) > 1e-6:
        raise SwarmbusError(f"{where}: key '{key}.latency_s' is {value!r}; it must be a whole number of clock steps "
                            f"(clock.step_s = {step_s:g} s): 0, {step_s:g}, {2 * step_s:g}, ... Under the sim clock "
                            f"the node's messages are published that much simulated time after the tick that made "
                            f"them, while the other nodes go on; the wall clock ignores it.")
    return round(value / step_s) * step_s


def _check_hosts_table(where: str, name: str, table: Any) -> None:
    """One ``[hosts.NAME]`` table: its Zenoh settings and the pre-flight options (see docs/distributed.md)."""
    key = f"hosts.{name}"
    _check_keys(where, key, table, HOST_KEYS)
    _check_type(where, f"{key}.zenoh", table.get("zenoh", {}), dict)
    _check_type(where, f"{key}.description", table.get("description", ""), str)
    if not isinstance(table.get("record", True), bool):
        raise SwarmbusError(f"{where}: key '{key}.record' must be true or false (false: this host runs no recorder; "
                            f"one host of a rig records every host's messages).")
    if not isinstance(table.get("preflight", False), bool):
        raise SwarmbusError(f"{where}: key '{key}.preflight' must be true or false (true: run the doctor's checks "
                            f"before starting this host's nodes and refuse to start while one fails).")
    for opt in ("preflight_wait_s", "max_clock_offset_ms"):
        if opt in table:
            _check_number(where, f"{key}.{opt}", table[opt], gt=0.0, what="a positive number")


def _check_record_table(where: str, table: Any) -> None:
    """The ``[record]`` table's own keys; the recorder plugin's parameters are checked with the plugin."""
    _check_keys(where, "record", table, RECORD_KEYS)
    _check_type(where, "record.path", table.get("path", ""), str)
    if "path" in table and not table["path"].strip():
        raise SwarmbusError(f"{where}: key 'record.path' is empty; give a file name such as "
                            f"\"runs/{{rig}}-{{time}}.mcap\" (or enabled = false to record nothing).")
    if not isinstance(table.get("enabled", True), bool):
        raise SwarmbusError(f"{where}: key 'record.enabled' must be true or false, not {table['enabled']!r}.")
    _check_type(where, "record.plugin", table.get("plugin", ""), str)


def _check_number(where: str, key: str, value: Any, *, what: str, gt: float | None = None,
                  ge: float | None = None, le: float | None = None) -> None:
    """Refuse anything but a finite int or float within the bounds, naming the key and what is allowed."""
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) \
        and (gt is None or value > gt) and (ge is None or value >= ge) and (le is None or value <= le)
    if not ok:
        bounds = " and ".join(b for b in (f"> {gt:g}" if gt is not None else "", f">= {ge:g}" if ge is not None
                                          else "", f"<= {le:g}" if le is not None else "") if b)
        raise SwarmbusError(f"{where}: key '{key}' must be {what}, finite" + (f" and {bounds}" if bounds else "")
                            + f", not {value!r} (NaN and infinity are refused).")


def _check_name(where: str, key: str, value: Any, what: str = "rig name") -> None:
    """A rig, node or host name: one plain Zenoh key chunk (see NAME_PATTERN)."""
    if not isinstance(value, str) or not NAME_PATTERN.fullmatch(value):
        raise SwarmbusError(f"{where}: key '{key}' is {value!r}; a {what} must be {NAME_RULE}, e.g. \"lab-1\".")


def _check_keys(where: str, prefix: str, table: Any, allowed: set[str]) -> None:
    if not isinstance(table, dict):
        raise SwarmbusError(f"{where}: key '{prefix}' must be a table.")
    for key in table:
        if key not in allowed:
            full = f"{prefix}.{key}" if prefix else key
            close = difflib.get_close_matches(key, sorted(allowed), n=1, cutoff=0.5)
            hint = f' Did you mean "{close[0]}"?' if close else ""
            allowed_text = ", ".join(sorted(k for k in allowed if not k.startswith("_")))
            raise SwarmbusError(f"{where}: unknown key '{full}'.{hint} Allowed here: {allowed_text}.")


def _check_type(where: str, key: str, value: Any, tp: type) -> None:
    if not isinstance(value, tp):
        names = {str: "a string", int: "an integer", dict: "a table"}
        raise SwarmbusError(f"{where}: key '{key}' must be {names.get(tp, tp.__name__)}, not {value!r}.")
