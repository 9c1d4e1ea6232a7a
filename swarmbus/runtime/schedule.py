"""The sim clock's scheduling rules, shared by the host's clock and the node processes: which step a rate
ticks at, and which of the arrived messages a tick counts."""

from __future__ import annotations

from collections import Counter
from typing import Any, TypeVar

Arrival = TypeVar("Arrival", bound=tuple[Any, ...])


def rate_due(step: int, step_s: float, rate_hz: float) -> bool:
    """Whether a node of ``rate_hz`` ticks at clock step ``step`` (always at step 0; never at rate 0)."""
    if rate_hz <= 0:
        return False
    if step == 0:
        return True
    eps = 1e-9
    return int(step * step_s * rate_hz + eps) > int((step - 1) * step_s * rate_hz + eps)


def take_expected(pending: list[Arrival], expect: dict[str, int],
                  delivered: Counter[str]) -> tuple[list[Arrival], list[Arrival]]:
    """Split arrived messages into those a tick counts (up to ``expect`` per topic) and those it does not.

    An arrival is a tuple whose first item is its topic. ``delivered`` (messages handed over so far, per
    topic) is updated; the rest stays pending in arrival order.
    """
    batch, rest = [], []
    for item in pending:
        topic = item[0]
        if delivered[topic] < expect.get(topic, 0):
            delivered[topic] += 1
            batch.append(item)
        else:
            rest.append(item)
    return batch, rest
