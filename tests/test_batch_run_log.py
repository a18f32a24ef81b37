"""runs.jsonl: appended run by run, read back with a cut-off line detected, resumed safely."""

import dataclasses
import json

import pytest

from drake_ibvs import cli
from drake_ibvs.batch import RunLog, RunSpec
from drake_ibvs.batch.run_log import check_options
from drake_ibvs.batch.specs import failed_row
from drake_ibvs.errors import DrakeIbvsError

SPECS = [RunSpec(f"random-{i}", "direct+true", i, duration=2.0, scenario="abc") for i in range(3)]


def test_append_writes_one_line_per_run_and_reads_back(tmp_path):
    log = RunLog(tmp_path / "runs.jsonl")
    assert log.read() == ([], None)  # no file yet: no runs
    rows = [failed_row(spec, f"reason {i}") for i, spec in enumerate(SPECS)]
    for row in rows:
        log.append(row)
    log.close()
    lines = (tmp_path / "runs.jsonl").read_text().splitlines()
    assert [json.loads(line) for line in lines] == rows
    assert log.read() == (rows, None)


def test_a_cut_off_last_line_is_dropped_and_the_file_repaired(tmp_path):
    path = tmp_path / "runs.jsonl"
    log = RunLog(path)
    log.append(failed_row(SPECS[0], "first"))
    log.close()
    whole = path.read_bytes()
    second = json.dumps(failed_row(SPECS[1], "second")).encode()
    for cut in (1, len(second) // 2, len(second)):  # even a whole object without its newline
        path.write_bytes(whole + second[:cut])
        rows, cut_at = log.read()
        assert [r["error"] for r in rows] == ["first"] and cut_at == len(whole)
        rows, dropped = log.resume(SPECS)
        assert dropped and [r["error"] for r in rows] == ["first"]
        assert path.read_bytes() == whole  # valid JSONL again
    log.append(failed_row(SPECS[1], "second"))
    log.close()
    assert [r["error"] for r in log.read()[0]] == ["first", "second"]


def test_a_line_that_is_not_a_run_is_refused_with_its_number(tmp_path):
    path = tmp_path / "runs.jsonl"
    good = json.dumps(failed_row(SPECS[0], "x"))
    for bad in ("{not json", '{"task": "random-1"}', "[1, 2]"):
        path.write_text(f"{good}\n{bad}\n{good}\n")
        with pytest.raises(DrakeIbvsError, match="line 2 of .* is not a run"):
            RunLog(path).resume(SPECS)


def test_resuming_with_another_option_names_it(tmp_path):
    rows = [failed_row(spec, "x") for spec in SPECS]
    check_options(rows, SPECS)  # the same options: fine
    check_options(rows, [dataclasses.replace(s, task="paper-case1") for s in SPECS])  # not ours
    changes = {
        "features": ("rendered", "--features"),
        "renderer": ("gl", "--renderer"),
        "duration": (3.0, "--duration"),
        "noise_px": (1.0, "--noise"),
        "scenario": ("def", "the task's scenario"),
    }
    for field, (value, option) in changes.items():
        changed = [dataclasses.replace(spec, **{field: value}) for spec in SPECS]
        with pytest.raises(DrakeIbvsError, match=f"{option} was .* now {value!r}"):
            check_options(rows, changed)
    old = [{k: v for k, v in rows[0].items() if k != "options"}]
    with pytest.raises(DrakeIbvsError, match="without their options"):
        check_options(old, SPECS)


def test_rewrite_replaces_the_file_whole(tmp_path):
    path = tmp_path / "runs.jsonl"
    log = RunLog(path)
    rows = [failed_row(spec, "x") for spec in SPECS]
    for row in rows:
        log.append(row)
    log.rewrite(rows[::-1])
    assert log.read() == (rows[::-1], None)
    assert [p.name for p in tmp_path.iterdir()] == ["runs.jsonl"]


def test_command_refuses_to_overwrite_runs_without_resume(tmp_path, capsys):
    (tmp_path / "runs.jsonl").write_text(json.dumps(failed_row(SPECS[0], "x")) + "\n")
    argv = ["compare", "random-0", "--controllers", "direct+true", "--output-dir", str(tmp_path)]
    assert cli.main(argv) == 2
    assert "already holds runs: add --resume" in capsys.readouterr().err
    assert cli.main(["compare", "random-0", "--resume"]) == 2
    assert "--resume needs the --output-dir" in capsys.readouterr().err
    # Resuming with another duration than the recorded run's (and another scenario digest).
    assert cli.main([*argv, "--resume", "--duration", "1"]) == 2
    err = capsys.readouterr().err
    assert "was run with other options: --duration was 2.0 (random-0 seed 0" in err


def test_a_file_that_cannot_be_written_is_a_clear_error(tmp_path):
    log = RunLog(tmp_path / "gone" / "runs.jsonl")
    with pytest.raises(DrakeIbvsError, match="cannot write .*--resume goes on"):
        log.append(failed_row(SPECS[0], "x"))
