"""Decode every message of a recording with Lichtblick's own JSON Schema parser, run by node.

    python tools/check_with_lichtblick.py runs/demo-*.mcap --lichtblick ~/src/lichtblick

The test suite checks recordings against a Python port of the rules (tests/support/viewer_rules.py); this
script checks the port against the real thing. It takes ``packages/mcap-support/src/parseJsonSchema.ts`` from
a Lichtblick checkout (a work tree, or a bare git directory read at HEAD), installs TypeScript and the
parser's one runtime dependency into a scratch folder with npm, compiles the parser, and feeds it every
channel's schema and every message; it prints per channel whether Lichtblick opens it, and for ``frame``
whether the decoded ``data`` is a JPEG. Exit status 1 when any channel is refused. Needs node and npm.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from mcap.reader import make_reader

PARSER = "packages/mcap-support/src/parseJsonSchema.ts"

CHECK_JS = r"""
const { parseJsonSchema } = require("./parseJsonSchema.js");
const readline = require("readline");
const parsers = new Map(); const results = new Map();
const rl = readline.createInterface({ input: process.stdin, crlfDelay: Infinity });
rl.on("line", (line) => {
  const rec = JSON.parse(line);
  let r = results.get(rec.topic);
  if (!r) { r = { schema: rec.name, messages: 0, error: null, jpeg: null }; results.set(rec.topic, r); }
  if (r.error) return;
  try {
    if (!parsers.has(rec.topic)) parsers.set(rec.topic, parseJsonSchema(JSON.parse(rec.schema), rec.name));
    const value = parsers.get(rec.topic).postprocessValue(JSON.parse(rec.message));
    if (rec.name === "foxglove.CompressedImage") {
      r.jpeg = value.data instanceof Uint8Array && value.data[0] === 0xff && value.data[1] === 0xd8;
    }
    r.messages++;
  } catch (e) { r.error = e.message; }
});
rl.on("close", () => { console.log(JSON.stringify(Object.fromEntries(results))); });
"""


def parser_source(lichtblick: Path) -> str:
    """parseJsonSchema.ts from a work tree, or from HEAD of a (bare) git directory."""
    path = lichtblick / PARSER
    if path.exists():
        return path.read_text()
    out = subprocess.run(["git", "-C", str(lichtblick), "show", f"HEAD:{PARSER}"], capture_output=True, text=True)
    if out.returncode != 0:
        raise SystemExit(f"{lichtblick}: no {PARSER} (neither a Lichtblick work tree nor its git directory): "
                         f"{out.stderr.strip()}")
    return out.stdout


def build(folder: Path, source: str) -> None:
    """Compile the parser in ``folder`` (types it imports from elsewhere are replaced by ``any``)."""
    lines = [line for line in source.splitlines() if "./types" not in line and "message-definition" not in line]
    text = "\n".join(lines).replace("MessageDefinitionField[]", "any[]")
    text = "type MessageDefinitionMap = Map<string, any>;\n" + text
    (folder / "parseJsonSchema.ts").write_text(text)
    (folder / "check.js").write_text(CHECK_JS)
    npm = shutil.which("npm")
    if npm is None:
        raise SystemExit("npm is not installed; install node and npm to run Lichtblick's parser.")
    subprocess.run([npm, "init", "-y"], cwd=folder, check=True, capture_output=True)
    subprocess.run([npm, "install", "--silent", "typescript@5", "@protobufjs/base64"], cwd=folder, check=True)
    subprocess.run(["npx", "tsc", "--module", "commonjs", "--target", "es2020", "--esModuleInterop",
                    "--skipLibCheck", "parseJsonSchema.ts"], cwd=folder, check=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("recording")
    ap.add_argument("--lichtblick", required=True, type=Path, help="Lichtblick work tree or git directory")
    args = ap.parse_args(argv)
    source = parser_source(args.lichtblick)
    with tempfile.TemporaryDirectory(prefix="lichtblick-parser-") as tmp:
        folder = Path(tmp)
        build(folder, source)
        proc = subprocess.Popen(["node", "check.js"], cwd=folder, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                text=True)
        assert proc.stdin is not None
        with open(args.recording, "rb") as f:
            for schema, channel, message in make_reader(f).iter_messages():
                proc.stdin.write(json.dumps({"topic": channel.topic, "name": schema.name if schema else "",
                                             "schema": schema.data.decode() if schema else "{}",
                                             "message": message.data.decode()}) + "\n")
        out, _ = proc.communicate()
    results = json.loads(out)
    refused = 0
    for topic, r in sorted(results.items()):
        if r["error"]:
            refused += 1
            print(f"REFUSED {topic} ({r['schema']}): {r['error']}")
        else:
            jpeg = "" if r["jpeg"] is None else f", image bytes are {'a JPEG' if r['jpeg'] else 'NOT a JPEG'}"
            print(f"ok      {topic} ({r['schema']}): {r['messages']} messages decoded{jpeg}")
    print(f"{len(results) - refused} of {len(results)} channels open in Lichtblick")
    return 1 if refused else 0


if __name__ == "__main__":
    sys.exit(main())
