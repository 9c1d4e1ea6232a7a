"""The scene tool draws what Foxglove's 3D panel needs, under Foxglove's exact schema name and fields."""

from __future__ import annotations

import json

from swarmbus_plugins.scene import Scene

from swarmbus.config.registry import registry
from swarmbus.contract.messages import (
    Candidates,
    PlannedPath,
    SelectedPath,
    Swarm,
    Target,
    Targets,
    encode,
    json_schema,
    schema_name,
)
from swarmbus.contract.testing import make_plugin


def test_scene_draws_maze_paths_targets_and_swarm_in_millimetres():
    world = registry().worlds["maze-default"]()
    scene, node = make_plugin(Scene, world=world)
    scene.on_message("swarm", Swarm(stamp_ns=0, x_um=300.0, y_um=400.0, heading_rad=0.5, length_um=200.0))
    scene.on_message("swarm", Swarm(stamp_ns=1, x_um=310.0, y_um=400.0, heading_rad=0.5, length_um=200.0))
    scene.on_message("targets", Targets(stamp_ns=1, targets=[Target(id=2, x_um=1000, y_um=900, radius_um=104),
                                                            Target(id=3, x_um=5, y_um=5, radius_um=104, active=False)]))
    pts = [(300.0, 400.0), (1000.0, 900.0)]
    scene.on_message("candidates", Candidates(stamp_ns=1, paths=[PlannedPath(target_id=2, points_um=pts,
                                                                             length_um=860.0, plan_time_s=0.01)]))
    scene.on_message("path", SelectedPath(stamp_ns=1, target_id=2, points_um=pts, length_um=860.0))
    scene.on_tick(2_000_000_000)
    update = json.loads(encode(node.last("scene")))
    by_id = {e["id"]: e for e in update["entities"]}
    assert set(by_id) == {"maze", "swarm", "trajectory", "targets", "candidates", "path"}
    assert len(by_id["maze"]["lines"]) == 1 + len(world.walls)
    assert by_id["path"]["lines"][0]["points"][1] == {"x": 1.0, "y": 0.9, "z": 0.0}
    spheres = by_id["targets"]["spheres"]
    assert spheres[0]["size"]["x"] == 0.208 and spheres[0]["color"] != spheres[1]["color"]
    assert by_id["swarm"]["timestamp"] == {"sec": 2, "nsec": 0} and by_id["swarm"]["frame_id"] == "maze_mm"
    scene.on_tick(2_500_000_000)  # the maze is redrawn every maze_every_s, not on every tick
    assert "maze" not in {e["id"] for e in json.loads(encode(node.last("scene")))["entities"]}


def test_scene_schema_is_foxglove_scene_update():
    from swarmbus.contract.foxglove import SceneUpdate

    assert schema_name(SceneUpdate, "scene") == "foxglove.SceneUpdate"
    schema = json_schema(SceneUpdate)
    assert {"entities", "deletions"} <= set(schema["properties"])
    assert registry().topics["scene"] is SceneUpdate
