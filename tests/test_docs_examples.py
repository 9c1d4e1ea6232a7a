"""Every example in README.md and docs/*.md runs as shown. The rules (also in docs/plugins.md, "Every example
in the docs runs"):

- ``python`` blocks whose first line is ``# PATH.py`` are files of the document's example distribution,
  written under a temporary folder on sys.path and imported; every Plugin they define is built with
  make_plugin, fed a sample message on each input, ticked, and must publish only its outputs with their
  topics' message types; a ``plan_once`` answers a query; the ``register_*`` hooks must register what the
  module defines; ``test_*.py`` files have their ``test_*`` functions called. Other python blocks run as
  scripts after the files.
- ``toml`` blocks name what they are in their first line: ``# profiles/NAME.toml`` (a profile, validated in a
  copy of profiles/ so its ``extends`` resolves), ``# part of profiles/NAME.toml`` (merged over that profile
  and validated), ``# pyproject.toml ...`` (its ``swarmbus`` entry points name the distribution's modules) or
  ``# world NAME.toml`` (a world file).
- ``sh`` blocks: every ``swarmbus ...`` line parses with the real command line (verbs, options, arguments and
  their types); every ``python tools/NAME.py ...`` line names a script in tools/ and options it defines.
  Inline code that starts with ``swarmbus `` names a real verb and real options.
- Any other language, a toml block without such a first line, or a command in an unmarked block, fails.

``test_the_checks_fail_on_broken_examples`` feeds each check a broken example, so none of them can pass
vacuously.
"""

from __future__ import annotations

import contextlib
import importlib
import io
import json
import re
import shlex
import shutil
import subprocess
import sys
import textwrap
import tomllib
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import cv2
import msgspec
import numpy as np
import pytest
from conftest import pip_install
from markdown_it import MarkdownIt
from support.cli import swarmbus

from swarmbus.config.profile import load_profile
from swarmbus.config.world import World, load_world_toml
from swarmbus.config.world_source import open_world
from swarmbus.contract.messages import (
    TOPICS,
    Candidates,
    Command,
    Frame,
    Header,
    PlannedPath,
    SelectedPath,
    Swarm,
    Target,
    Targets,
    Truth,
    json_schema,
)
from swarmbus.contract.planning import PlanResult, query_planner
from swarmbus.contract.plugin import KINDS, Plugin
from swarmbus.contract.testing import make_plugin
from swarmbus.record.mcap_file import read_recording

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
SHELL = {"sh", "shell", "bash", "console"}
COMMAND = re.compile(r"^\s*(?:\S+\$\s+)?(?:\S*/)?(?:swarmbus|python3?)\s")


@dataclass
class Block:
    doc: str
    line: int
    lang: str
    text: str

    @property
    def where(self) -> str:
        return f"{self.doc}:{self.line}"

    @property
    def first(self) -> str:
        return self.text.splitlines()[0].strip() if self.text.strip() else ""


def parse(path: Path) -> tuple[list[Block], list[tuple[int, str]]]:
    """The fenced blocks of a Markdown file, and its inline code spans with their line numbers."""
    tokens = MarkdownIt().parse(path.read_text())
    name = str(path.relative_to(ROOT))
    blocks = [Block(name, t.map[0] + 1, t.info.split()[0] if t.info.strip() else "", t.content)
              for t in tokens if t.type == "fence" and t.map]
    spans = [(t.map[0] + 1, c.content) for t in tokens if t.type == "inline" and t.map
             for c in t.children or [] if c.type == "code_inline"]
    return blocks, spans


def doc_id(path: Path) -> str:
    return str(path.relative_to(ROOT))


# --- the CLI, for parsing command lines -------------------------------------------------------------------
@cache
def cli() -> Any:
    """The real swarmbus command tree (the click objects typer builds), every verb registered."""
    import typer.main

    from swarmbus import cli as cli_module

    if not cli_module.app.registered_commands:
        cli_module._register_all()
    return typer.main.get_command(cli_module.app)


#: Root options whose eager callbacks act (install a completion script), so they are named, not parsed.
ACTING = {"--install-completion", "--show-completion"}


def check_command_line(args: list[str]) -> None:
    """Parse ``swarmbus ARGS`` with the real command line; raise (click's UsageError, BadParameter) if invalid."""
    from typer import Exit
    from typer.core import TyperGroup

    if ACTING & set(args):
        assert set(args) <= ACTING | {"--debug"}, f"{args}: {sorted(ACTING)} take no other arguments"
        assert all(any(a in p.opts for p in cli().params) for a in ACTING & set(args))
        return
    cmd, name, parent, rest = cli(), "swarmbus", None, list(args)
    with contextlib.redirect_stdout(io.StringIO()):
        while True:
            try:
                ctx = cmd.make_context(name, rest, parent=parent)
            except Exit:  # --help, --version
                return
            if not isinstance(cmd, TyperGroup):
                return
            protected = getattr(ctx, "_protected_args", None)
            rest = [*(ctx.protected_args if protected is None else protected), *ctx.args]
            if not rest:
                return
            name, cmd, rest = cmd.resolve_command(ctx, rest)
            assert cmd is not None, f"no command {name!r}"
            parent = ctx


def check_inline_command(text: str) -> None:
    """``swarmbus VERB [--opt ...] PLACEHOLDERS``: the verb exists and every --option is one of its options."""
    from typer.core import TyperGroup

    words = text.split()[1:]
    cmd = cli()
    options = {"--help", *(o for p in cmd.params for o in p.opts)}
    while words and words[0].startswith("-"):
        assert words[0] in options, f"{text!r}: {words[0]} is no option of swarmbus"
        words.pop(0)
    while isinstance(cmd, TyperGroup) and words:
        if words[0] in ("...", "VERB"):
            return
        sub = cmd.get_command(None, words[0])  # type: ignore[arg-type]
        assert sub is not None, f"{text!r}: swarmbus has no command {' '.join(words[:1])!r}"
        cmd = sub
        words.pop(0)
    known = options | {o for p in cmd.params for o in (*p.opts, *p.secondary_opts)}
    for word in words:
        opt = word.strip("[]()").split("=")[0]
        if opt.startswith("-") and opt not in ("-", "--"):
            assert opt in known, f"{text!r}: {opt} is no option of swarmbus {cmd.name}"


@cache
def tool_help(script: Path) -> str:
    return subprocess.run([sys.executable, str(script), "--help"], capture_output=True, text=True, timeout=120,
                          cwd=ROOT).stdout


def check_tool_line(words: list[str]) -> None:
    """``python tools/NAME.py --opt ...``: the script exists and defines every option given."""
    script = ROOT / words[0]
    if script.stem.isupper():  # a placeholder, as in tools/NAME.py
        return
    assert script.parent == ROOT / "tools" and script.is_file(), f"{words[0]}: no such script in tools/"
    source = script.read_text()
    for word in words[1:]:
        if word.startswith("--"):
            opt = word.split("=")[0]
            assert f'"{opt}"' in source or opt in tool_help(script), f"{words[0]} has no option {opt}"


def command_words(line: str) -> list[list[str]]:
    """The commands of a shell line (split at &&, ||, ;, |), without prompts (``host$``), VAR=value or `time`."""
    out = []
    for part in re.split(r"&&|\|\||;|\|", line):
        words = shlex.split(part, comments=True)
        if words and words[0].endswith("$"):
            words = words[1:]
        while words and (re.match(r"^[A-Z_][A-Z0-9_]*=", words[0]) or words[0] in ("time", "sudo")):
            words = words[1:]
        if words and words[0] == "nice" and len(words) > 2 and words[1] == "-n":
            words = words[3:]
        if words:
            out.append(words)
    return out


def check_shell_line(line: str) -> None:
    for words in command_words(line):
        program = Path(words[0]).name
        if program == "swarmbus":
            check_command_line(words[1:])
        elif re.fullmatch(r"python3?", program) and len(words) > 1 and words[1].startswith("tools/"):
            check_tool_line(words[1:])


# --- sample messages, for exercising a plugin ---------------------------------------------------------------
def samples() -> dict[str, Any]:
    swarm = Swarm(stamp_ns=0, x_um=300.0, y_um=300.0, heading_rad=0.5, length_um=200.0, confidence=1.0)
    targets = [Target(id=1, x_um=1500.0, y_um=1500.0, radius_um=104.0),
               Target(id=2, x_um=2500.0, y_um=600.0, radius_um=104.0)]
    paths = [PlannedPath(target_id=t.id, points_um=[(300.0, 300.0), (t.x_um, t.y_um)],
                         length_um=float(np.hypot(t.x_um - 300.0, t.y_um - 300.0)), plan_time_s=0.01)
             for t in targets]
    ok, jpeg = cv2.imencode(".jpg", np.full((60, 60, 3), 255, np.uint8))
    return {"swarm": swarm, "targets": Targets(stamp_ns=0, targets=targets),
            "candidates": Candidates(stamp_ns=0, paths=paths),
            "path": SelectedPath(stamp_ns=0, target_id=1, points_um=paths[0].points_um,
                                 length_um=paths[0].length_um, pending_ids=[2]),
            "command": Command(stamp_ns=0, alpha_d_rad=0.3, gamma_v_rad=0.8),
            "truth": Truth(stamp_ns=0, swarm=swarm, targets=targets),
            "frame": Frame.from_bytes(0, jpeg.tobytes(), "jpeg")}


def exercise(cls: type[Plugin], where: str) -> None:
    """Build the plugin on a LocalNode in the open world, feed every input, tick, check what it published."""
    assert cls.kind in KINDS, f"{where}: {cls.__name__}.kind {cls.kind!r} is not one of {KINDS}"
    plugin, node = make_plugin(cls, world=open_world("open"))
    sample = samples()
    for topic in cls.inputs:
        assert topic in sample, f"{where}: no sample message for input topic {topic!r}"
        plugin.on_message(topic, sample[topic])
    plugin.on_tick(100_000_000)
    plugin.close()
    assert node.published or not cls.outputs, f"{where}: {cls.name} published nothing on {cls.outputs}"
    for topic, msg in node.published:
        assert topic in cls.outputs, f"{where}: {cls.name} published on {topic!r}, not one of its outputs"
        if topic in TOPICS:
            assert isinstance(msg, TOPICS[topic]), f"{where}: {cls.name} put a {type(msg).__name__} on {topic!r}"
        msgspec.json.encode(msg)
    planner = query_planner(cls)
    if planner is not None:
        res = planner.plan_once(plugin.params, open_world("open"), (300.0, 300.0), (2700.0, 2700.0), 200.0, 0)
        assert isinstance(res, PlanResult) and res.success, f"{where}: {cls.name}.plan_once found no path: {res}"
        assert res.points_um[0] == (300.0, 300.0) and res.points_um[-1] == (2700.0, 2700.0)


def check_module(module: Any, where: str) -> None:
    """A module of an example distribution: its hooks register what it defines; its plugins work."""
    defined = [v for v in vars(module).values()
               if isinstance(v, type) and issubclass(v, Plugin) and v.__module__ == module.__name__]
    if hasattr(module, "register_plugins"):
        registered: list[type] = []
        module.register_plugins(registered.append)
        assert sorted(c.__name__ for c in registered) == sorted(c.__name__ for c in defined), where
    for cls in defined:
        exercise(cls, where)
    if hasattr(module, "register_worlds"):
        worlds: list[tuple[str, Any]] = []
        module.register_worlds(lambda name, factory: worlds.append((name, factory)))
        assert worlds and all(isinstance(f(), World) for _, f in worlds), where
    if hasattr(module, "register_topics"):
        topics: list[tuple[str, type]] = []
        module.register_topics(lambda topic, t: topics.append((topic, t)))
        assert topics and all(issubclass(t, Header) and json_schema(t) for _, t in topics), where


FILE = re.compile(r"^#\s*([\w./-]+\.py)\b")


def run_python(blocks: list[Block], where: Path) -> None:
    """Write the files of the document's distribution under ``where``, import and check them, run the rest."""
    files = [(b, FILE.match(b.first)) for b in blocks]
    for b, m in files:
        if m:
            target = where / m.group(1)
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_text(b.text)
    sys.path.insert(0, str(where))
    loaded = set(sys.modules)
    try:
        for b, m in files:
            if m is None:
                exec(compile(b.text, b.where, "exec"), {"__name__": "__docs__"})
                continue
            rel = Path(m.group(1))
            name = ".".join(rel.with_suffix("").parts).removesuffix(".__init__")
            module = importlib.import_module(name)
            if rel.name.startswith("test_"):
                tests = [f for n, f in vars(module).items() if n.startswith("test_") and callable(f)]
                assert tests, f"{b.where}: a test module without test_ functions"
                for test in tests:
                    test()
            else:
                check_module(module, b.where)
    finally:
        sys.path.remove(str(where))
        for name in set(sys.modules) - loaded:  # forget the document's modules only, not what they imported
            if str(getattr(sys.modules[name], "__file__", "") or "").startswith(str(where)):
                del sys.modules[name]


def profiles_copy(tmp: Path) -> Path:
    out = tmp / "profiles"
    if not out.exists():
        shutil.copytree(ROOT / "profiles", out)
    return out


def check_toml(block: Block, tmp: Path, files: set[str]) -> None:
    """Validate a toml block according to its first line (see the module's doc)."""
    first = block.first
    tomllib.loads(block.text)  # valid TOML at all
    if m := re.match(r"^#\s*profiles/([\w./-]+\.toml)\b", first):
        target = profiles_copy(tmp) / m.group(1)
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(block.text)
        load_profile(target)
    elif m := re.match(r"^#\s*part of profiles/([\w./-]+\.toml)\b", first):
        base = profiles_copy(tmp) / m.group(1)
        assert base.is_file(), f"{block.where}: profiles/{m.group(1)} does not exist"
        merged = base.with_name(f"docs-part-{block.line}.toml")
        merged.write_text(f"extends = {json.dumps(base.name)}\n{block.text}")
        load_profile(merged)
    elif first.startswith("# pyproject.toml"):
        data = tomllib.loads(block.text)
        points = data["project"]["entry-points"]["swarmbus"]
        assert data["project"]["name"] and data["project"]["version"] and points, block.where
        for module in points.values():
            path = module.replace(".", "/")
            assert f"{path}/__init__.py" in files or f"{path}.py" in files, \
                f"{block.where}: entry point {module!r} names no file the document shows"
    elif m := re.match(r"^#\s*world ([\w./-]+\.toml)\b", first):
        target = tmp / m.group(1)
        target.write_text(block.text)
        load_world_toml(target)
    else:
        raise AssertionError(f"{block.where}: a toml block must say what it is in its first line "
                             f"(# profiles/NAME.toml, # part of profiles/NAME.toml, # pyproject.toml, # world NAME.toml)")


def check_block_kind(block: Block) -> None:
    assert block.lang in {"python", "toml", "json", "", *SHELL}, f"{block.where}: unknown block language {block.lang!r}"
    if block.lang == "":
        for line in block.text.splitlines():
            assert not COMMAND.match(line), f"{block.where}: a command in a block not marked sh: {line!r}"


# --- the tests -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("doc", DOCS, ids=doc_id)
def test_code_blocks_have_known_kinds(doc: Path) -> None:
    blocks, _ = parse(doc)
    for block in blocks:
        check_block_kind(block)
        if block.lang == "json":
            json.loads(block.text)


@pytest.mark.parametrize("doc", DOCS, ids=doc_id)
def test_python_examples_run(doc: Path, tmp_path: Path) -> None:
    blocks = [b for b in parse(doc)[0] if b.lang == "python"]
    if not blocks:
        pytest.skip("no python example")
    run_python(blocks, tmp_path / "dist")


@pytest.mark.parametrize("doc", DOCS, ids=doc_id)
def test_toml_examples_are_valid(doc: Path, tmp_path: Path) -> None:
    blocks = parse(doc)[0]
    files = {m.group(1) for b in blocks if b.lang == "python" and (m := FILE.match(b.first))}
    tomls = [b for b in blocks if b.lang == "toml"]
    if not tomls:
        pytest.skip("no toml example")
    for block in tomls:
        check_toml(block, tmp_path, files)


@pytest.mark.parametrize("doc", DOCS, ids=doc_id)
def test_shell_examples_name_real_commands(doc: Path) -> None:
    blocks, spans = parse(doc)
    for block in blocks:
        if block.lang in SHELL:
            for i, line in enumerate(block.text.splitlines()):
                try:
                    check_shell_line(line)
                except Exception as exc:
                    raise AssertionError(f"{block.where}+{i + 1}: {line!r}: {exc}") from exc
    for line, text in spans:
        if text.startswith("swarmbus "):
            check_inline_command(text)
        elif m := re.match(r"^(?:python3? )?(tools/\S+\.py)(.*)$", text):
            check_tool_line([m.group(1), *m.group(2).split()])
        if re.match(r"^swarmbus(\.\w+){2,}", text):  # a module path (one dot is a schema name: swarmbus.Swarm)
            assert _importable(text), f"{doc_id(doc)}:{line}: {text!r} does not exist"


def _importable(dotted: str) -> bool:
    """``swarmbus.a.b[.attr]`` names a module or an attribute of one."""
    parts = dotted.split("(")[0].split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj: Any = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for attr in parts[i:]:
            if not hasattr(obj, attr):
                return False
            obj = getattr(obj, attr)
        return True
    return False


def test_paths_named_in_the_docs_exist() -> None:
    """Every `swarmbus/...`, `plugins/...`, `profiles/...`, `tools/...` or `docs/...` path in inline code."""
    missing = []
    planned = {"docs/safety.md", "docs/planners.md", "docs/foxglove.md", "docs/strategies.md", "docs/twin.md"}
    for doc in DOCS:
        for line, text in parse(doc)[1]:
            named = re.fullmatch(r"(swarmbus|plugins|profiles|tools|docs|tests)/[\w./-]*", text)
            if named and not (ROOT / text).exists() and text not in planned:
                missing.append(f"{doc_id(doc)}:{line}: {text}")
    assert not missing, "paths that do not exist:\n" + "\n".join(missing)


def test_the_readme_keeps_its_quick_start_and_length() -> None:
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 150
    test_command = "python3 -m venv .venv && .venv/bin/pip install -q -e '.[test]' && .venv/bin/pytest -n 2\n"
    assert ("python3 -m venv .venv && .venv/bin/pip install -q -e . && .venv/bin/swarmbus up profiles/demo.toml\n"
            + test_command) in text
    assert test_command in (ROOT / ".ci" / "run").read_text(), "CI must run the README's test command"


BROKEN_PLUGIN = '''
# swarmbus_broken/__init__.py
from swarmbus import Plugin, hookimpl
from swarmbus.contract.messages import Candidates


class Broken(Plugin):
    name, kind = "broken", "planner"
    inputs, outputs = ("swarm",), ("candidates",)

    def on_tick(self, now_ns):
        self.node.publish("candidates", Candidates(stamp_ns=now_ns, paths=[PlannedPath(target_id=1)]))


@hookimpl
def register_plugins(register):
    register(Broken)
'''


def test_the_checks_fail_on_broken_examples(tmp_path: Path) -> None:
    def block(lang: str, text: str) -> Block:
        return Block("broken.md", 1, lang, textwrap.dedent(text).lstrip("\n"))

    # the README's old mistake: a plugin that uses PlannedPath without importing it
    with pytest.raises(NameError, match="PlannedPath"):
        run_python([block("python", BROKEN_PLUGIN)], tmp_path / "a")
    wrong_topic = BROKEN_PLUGIN.replace('self.node.publish("candidates", Candidates(stamp_ns=now_ns, paths=['
                                        'PlannedPath(target_id=1)]))', 'self.node.publish("path", None)')
    with pytest.raises(AssertionError, match="not one of its outputs"):
        run_python([block("python", wrong_topic)], tmp_path / "b")
    with pytest.raises(Exception, match="unknown key 'polcy'"):
        check_toml(block("toml", '# profiles/x.toml\nextends = "demo.toml"\n[polcy]\n'), tmp_path, set())
    with pytest.raises(Exception, match="nodes.planner.params.KK"):
        check_toml(block("toml", "# part of profiles/ab/fig8-sm.toml\n[nodes.planner.params]\nKK = 3\n"),
                   tmp_path, set())
    with pytest.raises(AssertionError, match="first line"):
        check_toml(block("toml", "rig = 'x'\n"), tmp_path, set())
    with pytest.raises(AssertionError, match="names no file"):
        check_toml(block("toml", "# pyproject.toml\n[project]\nname = 'a'\nversion = '1'\n"
                                 "[project.entry-points.swarmbus]\na = 'swarmbus_a'\n"), tmp_path, set())
    for line in ("swarmbus frobnicate", "swarmbus up profiles/demo.toml --hots a", "swarmbus up",
                 "swarmbus compare a.toml b.toml --seeds many", "microscope$ .venv/bin/swarmbus record infos x",
                 "python tools/bench_bus.py --cont 3", "python tools/bench_nothing.py"):
        with pytest.raises(Exception):  # noqa: B017 - click's UsageError or BadParameter, or an AssertionError
            check_shell_line(line)
    for text in ("swarmbus frobnicate", "swarmbus up P.toml [--hots NAME]", "swarmbus --verbose up"):
        with pytest.raises(AssertionError):
            check_inline_command(text)
    with pytest.raises(AssertionError, match="not marked sh"):
        check_block_kind(block("", "swarmbus up profiles/demo.toml\n"))
    assert not _importable("swarmbus.latency.latency_chain")  # the old path, before the layers


@pytest.mark.slow
def test_the_readme_plugin_runs_in_a_real_run(tmp_path: Path, port: int) -> None:
    """`pip install swarmbus-myplanner`, then `plugin = "myplanner"` in a profile just works."""
    blocks = parse(ROOT / "README.md")[0]
    src = tmp_path / "swarmbus-myplanner"
    for b in blocks:
        if b.lang == "toml" and b.first.startswith("# pyproject.toml"):
            (src / "pyproject.toml").parent.mkdir(parents=True, exist_ok=True)
            (src / "pyproject.toml").write_text(b.text)
        elif b.lang == "python" and (m := FILE.match(b.first)):
            (src / m.group(1)).parent.mkdir(parents=True, exist_ok=True)
            (src / m.group(1)).write_text(b.text)
    site = pip_install(src, tmp_path / "build")
    listed = {p["name"]: p for p in json.loads(swarmbus("plugins", "--json", extra_path=site, check=True).stdout)}
    assert listed["myplanner"]["distribution"] == "swarmbus-myplanner" and listed["myplanner"]["kind"] == "planner"
    profile = tmp_path / "run.toml"
    profile.write_text(textwrap.dedent("""
        rig = "docs"
        seed = 2
        [clock]
        mode = "sim"
        [world]
        name = "open"
        [nodes.sim]
        plugin = "simulator"
        [nodes.sim.params]
        n_targets = 2
        camera_fps = 0.0
        stop_when_done = false
        [nodes.detector]
        plugin = "truth"
        [nodes.planner]
        plugin = "myplanner"
        [nodes.selector]
        plugin = "shortest_path"
        [nodes.controller]
        plugin = "sm"
    """))
    rec_path = tmp_path / "run.mcap"
    swarmbus("up", str(profile), "--duration", "3", "--record", str(rec_path), "--port", str(port),
             extra_path=site, check=True, timeout=300)
    rec = read_recording(rec_path)
    candidates = rec.topic("candidates")
    assert len(candidates) >= 5 and all(m.data["source"] == "planner" for m in candidates)
    assert all(len(m.data["paths"]) == 2 for m in candidates[1:])  # both targets, from the second plan on
    assert rec.topic("path") and rec.topic("command")
    assert rec.metadata["plugins"]["myplanner"] == "swarmbus-myplanner 0.1.0"
