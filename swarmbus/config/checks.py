"""What ``swarmbus check`` verifies beyond the profile's own keys, and ``swarmbus up`` verifies before it starts
anything: the world, each plugin's own check of its parameters against that world, the record path, and
the topic graph (two publishers of one topic, inputs nobody publishes).

Errors raise :class:`SwarmbusError` naming the file and the key; warnings come back as sentences, so `check`
and `up` print the same ones.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

from swarmbus.config.profile import Profile
from swarmbus.config.registry import registry
from swarmbus.contract.errors import SwarmbusError
from swarmbus.contract.params import build_params

#: The fields a ``[record] path`` template may use.
RECORD_FIELDS = ("rig", "time", "seed", "host")


@dataclass
class CheckResult:
    """What a profile passed with: its world (None without one) and the warnings to print."""

    world: Any
    warnings: list[str] = field(default_factory=list)


def check_profile(profile: Profile, host: str | None = None, record: str | Path | None = None) -> CheckResult:
    """Everything ``up`` would refuse at start-up because of the profile, refused now; warnings returned."""
    where = str(profile.path)
    world = profile.world()
    warnings: list[str] = []
    reg = registry()
    for spec in profile.nodes.values():
        cls = reg.plugins[spec.plugin].cls
        key = f"nodes.{spec.name}.params"
        params = build_params(cls, spec.params, where=f"{where}: key '{key}")
        try:
            notes = cls.check_config(params, world)
        except (SwarmbusError, ValueError) as exc:
            raise SwarmbusError(f"{where}: key '{key}' (plugin {spec.plugin}): {str(exc).rstrip('.')}.") from None
        warnings += [f"{where}: nodes.{spec.name} ({spec.plugin}): {n.rstrip('.')}." for n in notes]
    warnings += topic_warnings(profile)
    path = record_path(profile, host, record)
    if path is not None:
        warnings += check_record_path(path, "--record" if record is not None else f"{where}: key 'record.path'")
    _check_recorder(profile, where)
    return CheckResult(world, warnings)


def topic_warnings(profile: Profile) -> list[str]:
    """Two nodes that publish one topic, and inputs that no node of the profile publishes, named."""
    reg = registry()
    publishers: dict[str, list[str]] = {}
    readers: list[tuple[str, str]] = []
    for spec in profile.nodes.values():
        cls = reg.plugins[spec.plugin].cls
        if cls.wants_raw:
            continue  # a recorder or bridge takes whatever is there
        for topic in cls.outputs:
            if topic not in cls.override_outputs:
                publishers.setdefault(topic, []).append(f"{spec.name} ({spec.plugin})")
            else:
                publishers.setdefault(topic, [])
        readers += [(f"{spec.name} ({spec.plugin})", topic) for topic in cls.inputs
                    if topic not in cls.optional_inputs]
    out = []
    for topic, nodes in sorted(publishers.items()):
        if len(nodes) > 1:
            out.append(f"{profile.path}: topic '{topic}' has {len(nodes)} publishers: {', '.join(nodes)}; their "
                       f"messages interleave and every reader sees both. Disable one (enabled = false) unless "
                       f"that is meant.")
    for node, topic in readers:
        if topic not in publishers:
            out.append(f"{profile.path}: node {node} reads '{topic}', which no node of the profile publishes, so "
                       f"it never receives one.")
    return out


def record_path(profile: Profile, host: str | None, record: str | Path | None) -> Path | None:
    """The file a run of ``profile`` on ``host`` records to (as ``swarmbus up`` names it), or None."""
    table = profile.record
    if record is not None:
        return Path(record)
    if not (table.get("enabled", True) and profile.host_table(host).get("record", True)):
        return None
    template = table.get("path", "runs/{rig}-{time}.mcap")
    try:
        name = template.format(rig=profile.rig, time=datetime.now().strftime("%Y%m%d-%H%M%S"), seed=profile.seed,
                               host=host or "local")
    except (KeyError, IndexError, ValueError, AttributeError) as exc:
        raise SwarmbusError(f"{profile.path}: key 'record.path' is {template!r}, which is not a valid template "
                            f"({type(exc).__name__}: {exc}); it may use {', '.join('{' + f + '}' for f in RECORD_FIELDS)}"
                            f" and must double a literal brace ({{{{ or }}}}).") from None
    path = Path(name)
    return path if path.is_absolute() else Path.cwd() / path


def check_record_path(path: Path, where: str) -> list[str]:
    """Refuse a recording path that is a folder or lies under a file, or in a folder that cannot be written;
    warn when it replaces an existing file. The node logs go to ``PATH.logs`` beside it."""
    logs = Path(f"{path.with_suffix('')}.logs")
    if path.is_dir():
        raise SwarmbusError(f"{where}: {path} is a directory; give the recording's file name, e.g. "
                            f"{path / 'run.mcap'}.")
    for target, what in ((path, "recording"), (logs, "node log folder")):
        ancestor = target.parent
        while not ancestor.exists() and ancestor != ancestor.parent:
            ancestor = ancestor.parent
        if not ancestor.is_dir():
            raise SwarmbusError(f"{where}: the {what} {target} would lie under {ancestor}, which is a file, not a "
                                f"folder; choose another path.")
        if not os.access(ancestor, os.W_OK | os.X_OK):
            raise SwarmbusError(f"{where}: the {what} {target} cannot be written: the folder {ancestor} is not "
                                f"writable by this user.")
    if logs.exists() and not logs.is_dir():
        raise SwarmbusError(f"{where}: the node logs of {path} go to {logs}, which is a file; move it or choose "
                            f"another recording path.")
    if path.exists():
        return [f"{where}: {path} exists and the run replaces it; give another path to keep it."]
    return []


def _check_recorder(profile: Profile, where: str) -> None:
    """The ``[record]`` table against the recorder plugin: a known recorder and its parameters' bounds."""
    table = profile.record
    reg = registry()
    recorders = sorted(n for n, p in reg.plugins.items() if p.kind == "recorder")
    name = table.get("plugin")
    if name is not None and name not in recorders:
        raise SwarmbusError(f"{where}: key 'record.plugin' is {name!r}; installed recorder plugins: "
                            f"{', '.join(recorders) or '(none)'}.")
    if name is None and len(recorders) == 1:
        name = recorders[0]
    if name is None:
        return
    values = {k: table[k] for k in ("chunk_size", "compression") if k in table}
    build_params(reg.plugins[name].cls, values, where=f"{where}: key 'record")
