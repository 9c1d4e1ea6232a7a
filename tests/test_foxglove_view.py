"""A run opens in Foxglove-compatible viewers: recorded and live, on the simulated timeline, with the image annotated.

The demo profile runs as real processes; its recording is read with the ``mcap`` library and every channel is
parsed and every message decoded by the rules of Lichtblick's JSON Schema parser (tests/support/viewer_rules);
the live view is read by a real WebSocket client speaking the Foxglove WebSocket protocol, over loopback.
"""

from __future__ import annotations

import asyncio
import json
import signal
import struct
import subprocess
import time
from datetime import datetime
from pathlib import Path

import cv2
import jsonschema
import numpy as np
import pytest
import websockets
from conftest import SWARMBUS, run_cli
from mcap.reader import make_reader
from support.viewer_rules import Unsupported, parse_json_schema

from swarmbus.config.registry import registry
from swarmbus.contract.messages import TOPICS, json_schema
from swarmbus.record.mcap_file import read_recording

DEMO = Path(__file__).parents[1] / "profiles" / "demo.toml"
SUBPROTOCOL = "foxglove.sdk.v1"


@pytest.fixture(scope="module")
def demo_recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from swarmbus.runtime.bus import free_port

    path = tmp_path_factory.mktemp("demo") / "demo.mcap"
    run_cli("up", str(DEMO), "--duration", "4", "--record", str(path), "--port", str(free_port()), check=True,
            timeout=240)
    return path


def viewer_decode(path: Path) -> tuple[dict[str, str], dict[str, list[tuple[int, int, dict]]]]:
    """Schema name per topic and every message as a viewer decodes it: (log_time, publish_time, value)."""
    names: dict[str, str] = {}
    decoded: dict[str, list[tuple[int, int, dict]]] = {}
    posts = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages():
            if channel.id not in posts:
                assert schema is not None and schema.encoding == "jsonschema" and channel.message_encoding == "json"
                _, posts[channel.id] = parse_json_schema(json.loads(schema.data), schema.name)  # raises if refused
                names[channel.topic] = schema.name
            value = posts[channel.id](json.loads(message.data))
            decoded.setdefault(channel.topic, []).append((message.log_time, message.publish_time, value))
    return names, decoded


def test_every_channel_of_the_demo_recording_decodes_by_the_viewer_rules(demo_recording):
    names, decoded = viewer_decode(demo_recording)
    assert set(decoded) >= {"frame", "scene", "swarm", "targets", "candidates", "path", "command", "truth",
                            "annotations", "calibration", "tf", "motion"}
    assert names["frame"] == "foxglove.CompressedImage" and names["scene"] == "foxglove.SceneUpdate"
    assert names["annotations"] == "foxglove.ImageAnnotations" and names["tf"] == "foxglove.FrameTransforms"
    assert names["calibration"] == "foxglove.CameraCalibration"
    # The frame's image: base64 in the JSON, bytes after the viewer's decoding, a JPEG of the calibrated size.
    _, _, frame = decoded["frame"][-1]
    assert isinstance(frame["data"], bytes) and frame["data"][:2] == b"\xff\xd8" and frame["format"] == "jpeg"
    image = cv2.imdecode(np.frombuffer(frame["data"], np.uint8), cv2.IMREAD_GRAYSCALE)
    calibration = decoded["calibration"][-1][2]
    assert image.shape == (calibration["height"], calibration["width"])
    assert frame["frame_id"] == calibration["frame_id"] == decoded["tf"][-1][2]["transforms"][0]["child_frame_id"]
    assert set(frame["timestamp"]) == {"sec", "nsec"}
    # The fields the design fixes keep their names and shapes: points_um is a list of [x, y].
    path = next(v for _, _, v in decoded["path"] if v["points_um"])
    assert all(len(p) == 2 for p in path["points_um"])
    notes = decoded["annotations"][-1][2]
    assert notes["circles"] and notes["points"] and {"x", "y"} == set(notes["circles"][0]["position"])


def test_recorded_schemas_are_self_contained_and_still_validate_every_message(demo_recording):
    with open(demo_recording, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        schemas = {c.topic: json.loads(summary.schemas[c.schema_id].data) for c in summary.channels.values()}
        for topic, schema in schemas.items():
            assert "$ref" not in json.dumps(schema) and "$defs" not in schema, topic
        checked = set()
        for _, channel, message in reader.iter_messages():
            if channel.topic not in checked:  # the first message of each channel against the full schema
                jsonschema.validate(json.loads(message.data), schemas[channel.topic])
                checked.add(channel.topic)
    bad = json.loads(json.dumps(next(iter(read_recording(demo_recording, topics={"path"}).topic("path"))).data))
    bad["points_um"] = [[1.0, 2.0, 3.0]]
    with pytest.raises(jsonschema.ValidationError):  # the allOf part still checks points_um in full
        jsonschema.validate(bad, schemas["path"])


def test_the_viewer_rules_refuse_what_lichtblick_refuses():
    """The port of the rules is no rubber stamp: msgspec's raw schemas and arrays of pairs are refused."""
    import msgspec

    from swarmbus.contract.messages import Frame, SelectedPath

    with pytest.raises(Unsupported, match="timestamp"):
        raw = msgspec.json.schema(Frame)
        parse_json_schema(raw["$defs"]["Frame"], "foxglove.CompressedImage")
    with pytest.raises(Unsupported, match="array item points_um"):
        parse_json_schema({"type": "object", "properties": {"points_um": {"type": "array", "items": {
            "type": "array", "items": {"type": "number"}}}}}, "swarmbus.SelectedPath")
    for msg_type in {**TOPICS, **registry().topics}.values():
        parse_json_schema(json_schema(msg_type), msg_type.__name__)
    assert "points_um" in json_schema(SelectedPath)["required"]


def test_sim_recording_plays_on_simulated_time_from_the_runs_real_start(demo_recording):
    _, decoded = viewer_decode(demo_recording)
    rec = read_recording(demo_recording, topics={"frame", "command"})
    started = datetime.fromisoformat(rec.metadata["run"]["started"]).timestamp()
    assert abs(started - time.time()) < 3600  # a real date, this run's
    epoch_ns = int(rec.metadata["time_base"]["sim_epoch_ns"])
    assert abs(epoch_ns / 1e9 - started) < 1e-3
    frames = decoded["frame"]
    for (log_time, publish_time, value), msg in zip(frames, rec.topic("frame"), strict=True):
        stamp = value["timestamp"]["sec"] * 1_000_000_000 + value["timestamp"]["nsec"]
        assert log_time == epoch_ns + stamp == epoch_ns + msg.stamp_ns
        assert publish_time == msg.receipt_ns and publish_time >= epoch_ns  # the wall time of receipt
    steps = np.diff([f[0] for f in frames])
    assert np.all(steps == 100_000_000)  # 10 frames/s of simulated time, whatever the wall time took
    with open(demo_recording, "rb") as f:
        stats = make_reader(f).get_summary().statistics
    assert stats.message_start_time == epoch_ns and stats.message_end_time - stats.message_start_time <= 4e9


def test_latency_metrics_still_read_receipt_times_of_a_sim_recording(demo_recording):
    from swarmbus.analysis.metrics import compute_metrics

    metrics = compute_metrics(read_recording(demo_recording)).metrics
    latency = metrics["latency_mean_s"]
    assert "receipt" in latency.label and latency.value is not None and 0 < latency.value < 30


# --- the live view -----------------------------------------------------------------------------------------

async def _receive_live(port: int, wanted: set[str], timeout_s: float) -> dict[str, tuple[dict, int, bytes]]:
    """Connect to the Foxglove WebSocket server, subscribe the ``wanted`` topics, return the first of each."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            ws = await websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL], max_size=None,
                                          open_timeout=5)
            break
        except (TimeoutError, OSError, websockets.InvalidHandshake):
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.2)
    got: dict[str, tuple[dict, int, bytes]] = {}
    subscribed: dict[int, dict] = {}
    advertised: dict[str, dict] = {}
    tries, asked = 0, time.monotonic()

    async def subscribe(channels: list[dict]) -> None:
        """Subscribe each channel under a fresh id: a subscription the server refused (a channel it did not know
        yet, as foxglove-sdk sometimes answers right after advertising it) is asked again under another."""
        nonlocal tries, asked
        tries, asked = tries + 1, time.monotonic()
        subs = [{"id": 1000 * tries + c["id"], "channelId": c["id"]} for c in channels]
        subscribed.update({1000 * tries + c["id"]: c for c in channels})
        if subs:
            await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    async with ws:
        while set(got) < wanted:
            if time.monotonic() - asked > 2.0:  # what has not come since is asked again
                await subscribe([c for topic, c in advertised.items() if topic not in got])
            try:
                raw = await asyncio.wait_for(ws.recv(), min(2.0, max(0.1, deadline - time.monotonic())))
            except TimeoutError:
                if time.monotonic() > deadline:
                    raise
                continue
            if isinstance(raw, str):
                msg = json.loads(raw)
                if msg.get("op") == "advertise":
                    fresh = [c for c in msg["channels"] if c["topic"] in wanted]
                    advertised.update({c["topic"]: c for c in fresh})
                    await subscribe(fresh)
            elif raw[0] == 1:  # message data: opcode, subscription id, log time, payload
                _, sub_id, log_time = struct.unpack_from("<BIQ", raw)
                channel = subscribed[sub_id]
                got.setdefault(channel["topic"], (channel, log_time, raw[13:]))
    return got


def test_live_view_serves_frames_scene_and_commands_during_a_run(tmp_path):
    from swarmbus.runtime.bus import free_port

    ws_port = free_port()
    profile = tmp_path / "live.toml"
    # the run must outlast the client's connection on a busy machine: it is stopped once the messages arrived
    profile.write_text(f'extends = "{DEMO}"\n[clock]\nduration_s = 600.0\n[nodes.sim.params]\nstop_when_done = false\n'
                       f'[nodes.live]\nplugin = "foxglove"\n[nodes.live.params]\nport = {ws_port}\n')
    run = subprocess.Popen([SWARMBUS, "up", str(profile), "--record", str(tmp_path / "live.mcap"),
                            "--port", str(free_port())], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    closed: websockets.ConnectionClosed | None = None
    try:
        wanted = {"frame", "scene", "command", "annotations"}
        try:
            got = asyncio.run(_receive_live(ws_port, wanted, timeout_s=120))
        except websockets.ConnectionClosed as exc:  # reported below with the run's own log
            closed, got = exc, {}
        still_running = run.poll() is None
    finally:
        run.send_signal(signal.SIGINT)
        try:
            out, err = run.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            run.kill()
            out, err = run.communicate()
    assert closed is None, (f"the live view closed the connection ({closed}) while the run was "
                            f"{'still going' if still_running else 'over'}; the run's log ends:\n{err[-4000:]}")
    assert still_running, "the messages must arrive while the run is going on"
    schemas = registry().topic_schemas()
    for topic, (channel, log_time, payload) in got.items():
        assert [channel["schemaName"], channel["schema"]] == schemas[topic]
        assert channel["encoding"] == "json" and channel["schemaEncoding"] == "jsonschema"
        _, post = parse_json_schema(json.loads(channel["schema"]), channel["schemaName"])
        value = post(json.loads(payload))
        assert log_time > 1_600_000_000 * 10**9  # the run's real date plus simulated time
        if topic == "frame":
            image = cv2.imdecode(np.frombuffer(value["data"], np.uint8), cv2.IMREAD_GRAYSCALE)
            assert image is not None and image.size > 0
        if topic == "command":
            assert {"alpha_d_rad", "gamma_v_rad"} <= set(value)
        if topic == "scene":
            assert value["entities"]
    assert run.returncode in (0, 130), err[-3000:]


def test_live_view_refuses_a_port_in_use_with_a_clear_error(tmp_path):
    import socket

    from swarmbus.runtime.bus import free_port

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        profile = tmp_path / "busy.toml"
        profile.write_text(f'extends = "{DEMO}"\n[nodes.live]\nplugin = "foxglove"\n[nodes.live.params]\n'
                           f'port = {busy.getsockname()[1]}\n')
        out = run_cli("up", str(profile), "--duration", "1", "--record", str(tmp_path / "busy.mcap"),
                      "--port", str(free_port()), timeout=120)
    assert out.returncode != 0
    assert "Foxglove WebSocket server cannot listen" in out.stdout + out.stderr


def test_the_shipped_layout_shows_topics_and_fields_the_recording_has(demo_recording):
    layout = json.loads((Path(__file__).parents[1] / "docs" / "foxglove-layout.json").read_text())
    _, decoded = viewer_decode(demo_recording)

    def panels(node):
        return [node] if isinstance(node, str) else panels(node["first"]) + panels(node["second"])

    shown = panels(layout["layout"])
    assert set(shown) == set(layout["configById"])
    assert {p.split("!")[0] for p in shown} == {"Image", "3D", "Plot"}
    image = layout["configById"]["Image!camera"]["imageMode"]
    assert {image["imageTopic"], image["calibrationTopic"], *image["annotations"]} <= set(decoded)
    plotted = [p["value"] for k, c in layout["configById"].items() if k.startswith("Plot") for p in c["paths"]]
    assert {"motion.distance_error_um", "motion.speed_um_s", "command.alpha_d_rad", "command.gamma_v_rad"} <= set(plotted)
    for value in plotted:
        topic, field = value.split(".", 1)
        assert all(isinstance(v[field], float | int) for _, _, v in decoded[topic]), value


def test_recorder_time_base_under_each_clock(tmp_path):
    """Sim: log_time = epoch + stamp, publish_time = receipt. Wall: log_time = receipt, publish_time = stamp."""
    from swarmbus_plugins.recorder import sim_epoch_ns

    from swarmbus.contract.messages import Swarm, encode
    from swarmbus.record.mcap_file import McapRecorder

    epoch = 1_797_000_000_000_000_000
    for clock, path in (("sim", tmp_path / "sim.mcap"), ("wall", tmp_path / "wall.mcap")):
        started = datetime.fromtimestamp(epoch / 1e9).astimezone().isoformat()
        rec = McapRecorder(path, sim_epoch_ns=sim_epoch_ns({"run": {"clock": clock, "started": started}}))
        for i in range(3):
            rec.write("swarm", encode(Swarm(stamp_ns=i * 100_000_000)), log_time_ns=epoch + 5_000_000_000 + i)
        rec.finish()
        back = read_recording(path).topic("swarm")
        assert [m.stamp_ns for m in back] == [0, 100_000_000, 200_000_000]
        assert [m.receipt_ns for m in back] == [epoch + 5_000_000_000 + i for i in range(3)]
        with open(path, "rb") as f:
            raw = [(m.log_time, m.publish_time) for _, _, m in make_reader(f).iter_messages()]
        if clock == "sim":
            assert raw == [(epoch + i * 100_000_000, epoch + 5_000_000_000 + i) for i in range(3)]
        else:
            assert raw == [(epoch + 5_000_000_000 + i, i * 100_000_000) for i in range(3)]


HEADER_FIELDS = {"stamp_ns", "source", "seq", "parents", "wall_ns"}  # swarmbus's; Foxglove ignores them


def _unknown_fields(value: object, type_name: str, types: dict, where: str) -> list[str]:
    """Paths of JSON keys that Foxglove's schema of ``type_name`` does not define, recursively."""
    if type_name in ("google.protobuf.Timestamp", "google.protobuf.Duration"):  # {sec, nsec} in JSON
        return [] if isinstance(value, dict) and set(value) == {"sec", "nsec"} else [f"{where} (not sec/nsec)"]
    if isinstance(value, list):
        return [p for i, v in enumerate(value) for p in _unknown_fields(v, type_name, types, f"{where}[{i}]")]
    if not isinstance(value, dict):
        return []
    fields = types[type_name]
    out = []
    for key, sub in value.items():
        if key not in fields:
            out.append(f"{where}.{key}")
        elif fields[key] is not None:
            out += _unknown_fields(sub, fields[key], types, f"{where}.{key}")
    return out


def test_recorded_foxglove_messages_use_foxglove_field_names(demo_recording):
    """Every foxglove.* message has only Foxglove's field names and nesting (from foxglove-sdk's schemas)."""
    from support.foxglove_schemas import foxglove_fields

    names, decoded = viewer_decode(demo_recording)
    checked = set()
    for topic, schema_name in names.items():
        if not schema_name.startswith("foxglove."):
            continue
        types = foxglove_fields(schema_name.removeprefix("foxglove."))
        for _, _, value in decoded[topic][:20]:
            value = {k: v for k, v in value.items() if k not in HEADER_FIELDS}
            if "data" in value and isinstance(value["data"], bytes):
                value["data"] = None  # bytes after the viewer's decoding; the field name is what counts
            assert _unknown_fields(value, schema_name, types, topic) == []
        checked.add(schema_name)
    assert checked == {"foxglove.CompressedImage", "foxglove.SceneUpdate", "foxglove.ImageAnnotations",
                       "foxglove.CameraCalibration", "foxglove.FrameTransforms"}


def test_the_annotated_frame_figure_is_drawn_from_the_recording(demo_recording, tmp_path):
    """tools/render_annotated_frame.py draws the recorded annotations where they belong on the decoded frame."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("render_annotated_frame", Path(__file__).parents[1] / "tools" /
                                                  "render_annotated_frame.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    out = tmp_path / "frame.png"
    assert tool.main([str(demo_recording), "-o", str(out), "--time", "3", "--scale", "2"]) == 0
    image = cv2.imread(str(out))
    rec = read_recording(demo_recording, topics={"frame", "annotations"})
    frame = [f for f in rec.topic("frame") if f.stamp_ns <= 3e9][-1]
    notes = ([n for n in rec.topic("annotations") if n.stamp_ns == frame.stamp_ns]
             or [n for n in rec.topic("annotations") if n.stamp_ns <= frame.stamp_ns])[-1].data
    assert image.shape[:2] == (2 * 600, 2 * 600)
    for circle in notes["circles"]:  # the outline's colour on the circle's rim, on the right of its centre
        x = int(2 * (circle["position"]["x"] + circle["diameter"] / 2))
        y = int(2 * circle["position"]["y"])
        b, g, r = image[y, x - 3:x + 3].astype(int).mean(axis=0)
        expect = circle["outline_color"]
        assert abs(r - 255 * expect["r"]) < 60 and abs(g - 255 * expect["g"]) < 60 and abs(b - 255 * expect["b"]) < 60
