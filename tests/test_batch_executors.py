"""The same runs whichever executor makes them: here, worker processes, a Dask LocalCluster."""

import json

import pytest

from drake_ibvs import batch
from drake_ibvs.errors import DrakeIbvsError

TASKS = ["random-0", "random-1"]
#: Plain IBVS with the exact J and with the Broyden estimate (exploratory motions, noisy
#: features: the seed matters), for one simulated second each.
CONTROLLERS = ["direct+true", "direct+broyden"]


def _without_wall_times(path):
    lines = []
    for line in path.read_text().splitlines():
        row = json.loads(line)
        del row["summary"]["wall_time_s"]
        lines.append(row)
    return lines


def test_the_runs_are_the_same_here_on_workers_and_on_dask(tmp_path):
    pytest.importorskip("distributed")
    ways = {
        "here": {"jobs": 1},
        "processes": {"jobs": 2},
        "dask": {"jobs": 2, "scheduler": "local"},
    }
    contents = {}
    for name, executor in ways.items():
        path = tmp_path / f"{name}.jsonl"
        rows = batch.compare(TASKS, CONTROLLERS, duration=1.0, runs_file=path, **executor)
        assert [(r["task"], r["controller"]) for r in rows] == [
            (t, c) for t in TASKS for c in CONTROLLERS
        ]
        assert all("summary" in row for row in rows), rows
        contents[name] = _without_wall_times(path)
    assert contents["processes"] == contents["here"]
    assert contents["dask"] == contents["here"]
    broyden = [row for row in contents["here"] if row["controller"] == "direct+broyden"]
    assert broyden[0]["final_q"] != broyden[1]["final_q"]  # not a trivially equal pair


def test_another_seed_is_another_run():
    rows = batch.compare(["random-0"], ["direct+broyden"], seeds=[0, 1], duration=1.0)
    assert [row["seed"] for row in rows] == [0, 1]
    assert rows[0]["summary"]["final_image_error_px"] != rows[1]["summary"]["final_image_error_px"]


def test_an_unreachable_scheduler_is_a_clear_error():
    dask = pytest.importorskip("dask")
    pytest.importorskip("distributed")
    quick = {"distributed.comm.timeouts.connect": "1s"}
    with dask.config.set(quick), pytest.raises(DrakeIbvsError, match="cannot reach the Dask"):
        batch.compare(["random-0"], ["direct+true"], scheduler="tcp://127.0.0.1:9", duration=1.0)
