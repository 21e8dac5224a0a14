"""``execution.map_values``: the scripts' sweep (benchmarks) through the execution layer, not a process pool."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from rina_logs import execution

sys.path.insert(0, str(Path(__file__).resolve().parent))
from helpers import fail_on, seeded_value


def test_values_come_back_in_item_order_here() -> None:
    seeds = [5, 3, 9, 1]
    assert execution.map_values(seeded_value, [(s,) for s in seeds], jobs=1) == [seeded_value(s) for s in seeds]


def test_a_failed_item_is_named_after_the_others_finished(tmp_path: Path) -> None:
    with pytest.raises(execution.TasksFailed) as caught:
        execution.map_values(fail_on, [(i, 1, tmp_path) for i in range(4)], jobs=1, desc="sweep")
    assert str(caught.value) == "sweep[1]: cannot process (ValueError: item 1 is bad)"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["done0", "done2", "done3"]


@pytest.mark.acceptance  # starts a LocalCluster of two worker processes (~10 s on 2 shared cores)
def test_two_local_workers_give_the_serial_values() -> None:
    items = [(s, 96) for s in range(6)]
    serial = execution.map_values(seeded_value, items, jobs=1)
    assert execution.map_values(seeded_value, items, jobs=2) == serial  # bit for bit: seeds are in the items
