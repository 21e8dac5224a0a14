"""Issue 3 acceptance through the twin harness (slow: ~8 minutes of simulated walking).

    .venv/bin/pytest -q -m slow tests/twin/test_twin_acceptance.py -s    # prints the table as JSON

Flat concrete, ideal sensors, WBIC controller. Mount only (1.50 kg): 0.5 m/s forward, 0.3 m/s lateral, 0.6 rad/s yaw
and the indoor operator mix, 60 s each, no fall, linear RMSE <= 0.10 m/s, angular RMSE <= 0.45 rad/s. 10 lb centred
still walks; 7.5 lb at F, L and FL walk with a larger error than mount only (indoor mix).
"""

from __future__ import annotations

import json

import pytest

from rina_logs.replay.twin.scenarios import get_scenario
from rina_logs.replay.twin.sim import simulate

DURATION_S = 60.0
RUNS = [("mount", "forward"), ("mount", "lateral"), ("mount", "yaw"), ("mount", "indoor"), ("10lb", "indoor"),
        ("7.5lb-F", "indoor"), ("7.5lb-L", "indoor"), ("7.5lb-FL", "indoor")]  # fmt: skip


@pytest.mark.slow
def test_acceptance_table() -> None:
    table = {}
    for payload, profile in RUNS:
        log = simulate(get_scenario(payload).with_overrides(profile=profile), duration=DURATION_S)
        rmse = log.tracking_rmse()
        table[f"{payload}/{profile}"] = {
            "fell": log.fell,
            "seconds": round(log.duration, 2),
            "linear_rmse": round(rmse.linear, 4),
            "angular_rmse": round(rmse.angular, 4),
        }
    print(json.dumps(table, indent=2))
    for key, row in table.items():
        assert not row["fell"], key
    for profile in ("forward", "lateral", "yaw", "indoor"):
        row = table[f"mount/{profile}"]
        assert row["linear_rmse"] <= 0.10 and row["angular_rmse"] <= 0.45, (profile, row)
    base = table["mount/indoor"]["linear_rmse"]
    for place in ("F", "L", "FL"):
        assert table[f"7.5lb-{place}/indoor"]["linear_rmse"] > base, place
