"""The one publish rule (contract.messages.fill_header), as LocalNode and the node runtime apply it."""

from __future__ import annotations

from swarmbus.contract.messages import Swarm, Targets, fill_header, message_id
from swarmbus.contract.testing import LocalNode


def test_header_names_the_sender_and_only_published_parents() -> None:
    seen = Swarm(stamp_ns=5, source="detector", seq=7)
    handmade = Swarm(stamp_ns=5)  # never published: it has no id to name
    cmd = Targets(stamp_ns=5)
    fill_header(cmd, "tracker", 3, [seen, handmade, object()])
    assert (cmd.source, cmd.seq, cmd.parents, cmd.wall_ns) == ("tracker", 3, ["detector/7"], 0)
    fill_header(cmd, "tracker", 4, [], wall_ns=123)
    assert (cmd.seq, cmd.parents, cmd.wall_ns) == (4, [], 123)
    assert message_id("detector", 7) == "detector/7"


def test_anything_but_a_message_is_published_untouched() -> None:
    raw = {"source": "x"}
    fill_header(raw, "node", 1, [])
    assert raw == {"source": "x"}


def test_local_node_numbers_its_messages_as_a_node_does() -> None:
    node = LocalNode("tracker")
    parent = Swarm(stamp_ns=0, source="detector", seq=1)
    node.publish("targets", Targets(stamp_ns=0), parents=[parent])
    node.publish("targets", Targets(stamp_ns=1), parents=[parent, Swarm(stamp_ns=1)])
    first, second = (m for _, m in node.published)
    assert (first.seq, second.seq) == (1, 2) and first.parents == second.parents == ["detector/1"]
    assert first.wall_ns == 0  # LocalNode has no wall clock: the field stays as built
