"""``drake-ibvs compare`` under fire: a worker killed, Ctrl-C, the parent killed, then resumed.

Each test starts a comparison of short runs (``--duration 1``, plain IBVS on random tasks) in a
subprocess of its own session; :data:`~drake_ibvs.batch.specs.HOLD_RUN_VARIABLE` makes one run
write its process id and wait, so that the test knows whom to kill and when. Every test checks
that no process of the session is left behind.
"""

import contextlib
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from drake_ibvs.batch import WORKER_DIED
from drake_ibvs.batch.specs import HOLD_RUN_VARIABLE

pytest.importorskip("distributed")

TASKS = ["random-0", "random-1", "random-2", "random-3"]
CONTROLLER = "direct+true"
TIMEOUT_S = 180.0


def _start(directory, *options, hold=None, pidfile=None):
    argv = [sys.executable, "-m", "drake_ibvs.cli", "compare", *TASKS, "--controllers"]
    argv += [CONTROLLER, "--duration", "1", "--output-dir", str(directory), *options]
    env = dict(os.environ)
    env.pop(HOLD_RUN_VARIABLE, None)
    if hold is not None:
        env[HOLD_RUN_VARIABLE] = f"{hold}:{CONTROLLER}:{pidfile}"
    return subprocess.Popen(
        argv,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group: the test can sweep it
    )


def _session_alive(pgid):
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


@contextlib.contextmanager
def _swept(process):
    """Kill whatever is left of the process's group at the end, and say if anything was."""
    try:
        yield process
    finally:
        with contextlib.suppress(ProcessLookupError):
            if process.poll() is None:
                os.killpg(process.pid, signal.SIGKILL)
        process.communicate()


def _no_process_left(pgid, within_s=15.0):
    deadline = time.monotonic() + within_s
    while _session_alive(pgid) and time.monotonic() < deadline:
        time.sleep(0.2)
    alive = _session_alive(pgid)
    with contextlib.suppress(ProcessLookupError):
        os.killpg(pgid, signal.SIGKILL)
    return not alive


def _wait_for(pidfile):
    deadline = time.monotonic() + TIMEOUT_S
    while not pidfile.exists():
        assert time.monotonic() < deadline, "the held run never started"
        time.sleep(0.1)
    return int(pidfile.read_text())


def _runs(directory):
    path = directory / "runs.jsonl"
    text = path.read_text() if path.exists() else ""
    assert text == "" or text.endswith("\n")
    return [json.loads(line) for line in text.splitlines()]


def _finish(process):
    out, err = process.communicate(timeout=TIMEOUT_S)
    return process.returncode, out, err


@pytest.mark.parametrize("executor", [["--jobs", "2"], ["--scheduler", "local", "--jobs", "2"]])
def test_a_killed_worker_is_one_failed_run_and_the_rest_go_on(tmp_path, executor):
    pidfile = tmp_path / "held.pid"
    with _swept(_start(tmp_path, *executor, hold="random-1", pidfile=pidfile)) as process:
        worker = _wait_for(pidfile)
        assert worker != process.pid
        os.kill(worker, signal.SIGKILL)
        code, out, err = _finish(process)
        assert code == 0, err
        assert _no_process_left(process.pid)
    runs = _runs(tmp_path)
    assert [run["task"] for run in runs] == TASKS  # every run once, in order
    for run in runs:
        if run["task"] == "random-1":
            assert run["error"] == WORKER_DIED and "summary" not in run
        else:
            assert "error" not in run and run["summary"]["sim_time_s"] > 0
    assert "random-1 seed 1 direct+true: error: worker died" in err
    assert out.splitlines()[2].split()[:5] == [CONTROLLER, "0/4", "0/4", "0/4", "1"]


@pytest.mark.parametrize("executor", [["--jobs", "2"], ["--scheduler", "local", "--jobs", "2"]])
def test_ctrl_c_stops_cleanly_and_resume_finishes(tmp_path, executor):
    pidfile = tmp_path / "held.pid"
    with _swept(_start(tmp_path, *executor, hold="random-1", pidfile=pidfile)) as process:
        _wait_for(pidfile)
        while len(_runs(tmp_path)) < 1:  # another run done meanwhile
            time.sleep(0.1)
        os.kill(process.pid, signal.SIGINT)  # as Ctrl-C, to the parent
        code, _, err = _finish(process)
        assert code == 130, err
        assert "interrupted:" in err and "--resume" in err and "Traceback" not in err
        assert _no_process_left(process.pid)  # the held worker was stopped
    done = _runs(tmp_path)
    assert 1 <= len(done) < len(TASKS)
    assert "random-1" not in [run["task"] for run in done]
    with _swept(_start(tmp_path, "--resume")) as process:  # here: no workers to start
        code, _, err = _finish(process)
        assert code == 0, err
    runs = _runs(tmp_path)
    assert [run["task"] for run in runs] == TASKS
    assert all("summary" in run for run in runs)
    assert [run for run in runs if run["task"] in {r["task"] for r in done}] == done  # kept


def test_the_parent_killed_then_resumed_gives_every_run_once(tmp_path):
    pidfile = tmp_path / "held.pid"
    with _swept(_start(tmp_path, "--jobs", "2", hold="random-3", pidfile=pidfile)) as process:
        worker = _wait_for(pidfile)
        os.kill(process.pid, signal.SIGKILL)
        process.wait(timeout=TIMEOUT_S)
        assert _no_process_left(process.pid)  # the workers die with their parent
        with pytest.raises(ProcessLookupError):
            os.kill(worker, 0)
    before = _runs(tmp_path)
    assert "random-3" not in [run["task"] for run in before]
    with open(tmp_path / "runs.jsonl", "a") as file:  # as if it died in the middle of a line
        file.write('{"task": "random-3", "seed": 3, "controller": "direct+t')
    with _swept(_start(tmp_path, "--resume")) as process:
        code, _, err = _finish(process)
        assert code == 0, err
        assert "a cut-off last line dropped" in err
    runs = _runs(tmp_path)
    assert [(run["task"], run["seed"], run["controller"]) for run in runs] == [
        (task, int(task.split("-")[1]), CONTROLLER) for task in TASKS
    ]
    assert all("summary" in run for run in runs)
