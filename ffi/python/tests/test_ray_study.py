"""The Ray executor of a study plan (turncoat.ray_study) against the local runner: the same
plan ends with the same summary rows, a run killed mid-way (its process, or the Ray worker
running it) is retried and the study completes, and a plan with a missing input is refused
before anything is submitted.

Needs the ``turncoat`` binary (``$TURNCOAT_BIN``, else ``cargo build --release -p turncoat-host``
in the cargo target directory) and, for the Ray tests, ``ray`` (``pip install 'ray[default]'``).
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
from pathlib import Path

import pytest

from turncoat import ray_study
from turncoat.ray_study import DONE_MARKER, FAILED_MARKER, StudyPlanError

ROOT = Path(__file__).resolve().parents[3]
SPEC = Path(__file__).parent / "data" / "ray_tiny.toml"
MARKER_FIELDS = {"id", "ok", "seconds", "error", "made_by"}
# run_tests.sh installs Ray and builds the binary: there, a missing one is a failure.
REQUIRED = os.environ.get("TURNCOAT_EXPECT_INSTALLED") == "1"


def _binary() -> Path | None:
    given = os.environ.get("TURNCOAT_BIN")
    if given:
        return Path(given)
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    found = target / "release" / "turncoat"
    return found if found.is_file() else None


@pytest.fixture(scope="module")
def turncoat() -> str:
    found = _binary()
    if found is None or not found.is_file():
        assert not REQUIRED, f"run_tests.sh built no turncoat binary at {found}"
        pytest.skip("no turncoat binary: set TURNCOAT_BIN or run cargo build --release -p turncoat-host")
    return str(found.resolve())


@pytest.fixture(scope="module")
def ray():
    if REQUIRED:
        import ray
    else:
        ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'ray[default]')")
    # A Ray instance of its own, even where `ray start` runs a cluster on this machine.
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def study(turncoat: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([turncoat, "study", *args], capture_output=True, text=True)


def plan_only(turncoat: str, folder: Path, spec: Path = SPEC) -> None:
    done = study(turncoat, "--spec", str(spec), "--out", str(folder), "--plan-only")
    assert done.returncode == 0, done.stderr


def run_ids(folder: Path) -> list[str]:
    return [run["id"] for run in json.loads((folder / "plan.json").read_text())["runs"]]


def csv_rows(path: Path) -> list[dict]:
    return list(csv.DictReader(path.read_text().splitlines()))


def metrics_without_clock(path: Path) -> list[dict]:
    """A run's metrics.csv without its clock column (RND pre-training has none)."""
    rows = csv_rows(path)
    for row in rows:
        row.pop("wall_seconds", None)
    return rows


@pytest.fixture(scope="module")
def local_study(turncoat, tmp_path_factory) -> Path:
    """The test spec run by the local runner (`turncoat study`), the reference."""
    folder = tmp_path_factory.mktemp("local") / "study"
    done = study(turncoat, "--spec", str(SPEC), "--out", str(folder))
    assert done.returncode == 0, done.stderr
    return folder


def test_ray_ends_with_the_local_runners_rows(ray, turncoat, local_study, tmp_path):
    folder = tmp_path / "study"
    plan_only(turncoat, folder)
    assert ray_study.run_study(folder, address="local", turncoat=turncoat, retries=1) == 0

    # summary.csv has no clock in it, and learned runs are deterministic given their seed:
    # the whole file agrees.
    header = (folder / "summary.csv").read_text().splitlines()[0]
    assert "second" not in header and "wall" not in header, header
    assert (folder / "summary.csv").read_text() == (local_study / "summary.csv").read_text()
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["failed_runs"] == [] and len(summary["groups"]) == 4
    for run_id in run_ids(folder):
        ours = json.loads((folder / run_id / DONE_MARKER).read_text())
        theirs = json.loads((local_study / run_id / DONE_MARKER).read_text())
        assert set(ours) == set(theirs) == MARKER_FIELDS, run_id
        assert (ours["id"], ours["ok"], ours["error"]) == (run_id, True, "")
        assert ours["made_by"] == theirs["made_by"], run_id  # one binary, one machine
        assert not (folder / run_id / FAILED_MARKER).exists()
        if (folder / run_id / "metrics.csv").is_file():
            assert metrics_without_clock(folder / run_id / "metrics.csv") == metrics_without_clock(
                local_study / run_id / "metrics.csv"
            ), run_id
    figures = sorted(p.name for p in (folder / "figures").iterdir())
    assert figures == sorted(p.name for p in (local_study / "figures").iterdir())
    assert (folder / "report.md").is_file() and "6m-1-qmix-cuda2-episode.tcrp" in figures

    # Finished runs are skipped: a second pass submits nothing and leaves every marker as it was.
    markers = {r: (folder / r / DONE_MARKER).read_text() for r in run_ids(folder)}
    said: list[str] = []
    assert ray_study.run_study(folder, address="local", turncoat=turncoat, say=said.append) == 0
    assert any("every run" in line for line in said), said
    assert {r: (folder / r / DONE_MARKER).read_text() for r in run_ids(folder)} == markers


KILLER = """#!/usr/bin/env bash
# Runs turncoat, except the first time it is asked for a run named in $KILL_PROCESS or
# $KILL_WORKER: then it starts the run, waits for its first checkpoint and kills it with
# SIGKILL, then itself (the task sees a process killed mid-way) or the Ray worker that
# started it (the task's worker dies mid-way).
real={real}
calls={calls}
out=""
prev=""
for a in "$@"; do
    if [ "$prev" = --out ]; then out="$a"; fi
    prev="$a"
done
echo "$out $*" >> "$calls"
for how in process worker; do
    if [ "$how" = process ]; then target={by_process}; else target={by_worker}; fi
    if [ -n "$out" ] && [ "$out" = "$target" ] && mkdir "$calls.$how" 2>/dev/null; then
        "$real" "$@" &
        child=$!
        while [ ! -f "$out/checkpoint.json" ] && kill -0 "$child" 2>/dev/null; do sleep 0.01; done
        kill -KILL "$child"
        if [ "$how" = worker ]; then kill -KILL "$PPID"; fi
        kill -KILL $$
    fi
done
exec "$real" "$@"
"""


def test_a_run_killed_mid_way_is_retried_and_the_study_completes(ray, turncoat, local_study, tmp_path):
    folder = tmp_path / "study"
    plan_only(turncoat, folder)
    by_process = "traitors/8m-1/qmix/minus_r-s1"
    by_worker = "traitors/6m-1/qmix/cuda2-s1"
    calls = tmp_path / "calls.txt"
    wrapper = tmp_path / "turncoat"
    wrapper.write_text(KILLER.format(real=turncoat, calls=calls, by_process=by_process, by_worker=by_worker))
    wrapper.chmod(0o755)

    assert ray_study.run_study(folder, address="local", turncoat=str(wrapper), retries=1) == 0

    started = [line.split() for line in calls.read_text().splitlines()]
    for run_id in (by_process, by_worker):
        attempts = [words[1:] for words in started if words[0] == run_id]
        assert len(attempts) == 2, (run_id, attempts)
        # The retry resumes from the checkpoint the killed attempt left.
        assert "--resume" not in attempts[0]
        assert attempts[1][-2:] == ["--resume", run_id], attempts[1]
    assert (tmp_path / "calls.txt.process").is_dir() and (tmp_path / "calls.txt.worker").is_dir()
    log = (folder / by_process / "log.txt").read_text()
    assert "ray_study: attempt 2 of 2 (the last exited with -9)" in log
    for run_id in run_ids(folder):
        assert json.loads((folder / run_id / DONE_MARKER).read_text())["ok"], run_id
        assert not (folder / run_id / FAILED_MARKER).exists(), run_id
        assert not list((folder / run_id).glob("replay-*.bin*")), run_id
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["failed_runs"] == []
    # A killed run resumes from a checkpoint that holds its replay buffer, so the learned
    # rows equal the uninterrupted local runner's, as the scripted ones do.
    ours = csv_rows(folder / "summary.csv")
    assert ours == csv_rows(local_study / "summary.csv")
    assert {row["method"] for row in ours} >= {"stop", "minus_r", "cuda2"}


def test_a_failing_run_is_reported_its_dependants_skipped_and_the_rest_goes_on(ray, turncoat, tmp_path):
    folder = tmp_path / "study"
    plan_only(turncoat, folder)
    rnd = "rnd/6m-1-qmix"
    wrapper = tmp_path / "turncoat"
    # Every attempt at the RND pre-training fails; nothing else does.
    wrapper.write_text(
        '#!/usr/bin/env bash\nif [ "$1" = pretrain-rnd ]; then echo "no predictor today" >&2; exit 3; fi\n'
        f'exec {turncoat} "$@"\n'
    )
    wrapper.chmod(0o755)

    status = ray_study.run_study(folder, address="local", turncoat=str(wrapper), retries=1)
    assert status != 0, "a study with a failed run exits non-zero"
    failed = json.loads((folder / rnd / FAILED_MARKER).read_text())
    assert set(failed) == MARKER_FIELDS and not failed["ok"]
    assert "no predictor today" in failed["error"]
    assert (folder / rnd / "log.txt").read_text().count("no predictor today") == 2, "one retry"
    dependant = json.loads((folder / "traitors/6m-1/qmix/cuda2-s1" / FAILED_MARKER).read_text())
    assert dependant["error"] == f"not run: {rnd} failed"
    summary = json.loads((folder / "summary.json").read_text())
    assert sorted(f["id"] for f in summary["failed_runs"]) == [rnd, "traitors/6m-1/qmix/cuda2-s1"]
    methods = {(g["map"], g["method"]) for g in summary["groups"]}
    assert methods == {("6m", "stop"), ("8m", "stop"), ("8m", "minus_r")}, "the others went on"


def test_a_plan_with_a_missing_input_is_refused_before_anything_is_submitted(turncoat, tmp_path, monkeypatch):
    folder = tmp_path / "study"
    folder.mkdir()
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC.read_text() + '\n[victims]\nqmix-8m = "victims-of-8m.blob"\n')
    (folder / "victims-of-8m.blob").write_bytes(b"there when planned")
    plan_only(turncoat, folder, spec)
    (folder / "victims-of-8m.blob").unlink()

    def no_ray():
        raise AssertionError("Ray was reached")

    monkeypatch.setattr(ray_study, "import_ray", no_ray)
    with pytest.raises(StudyPlanError, match="victims-of-8m.blob"):
        ray_study.run_study(folder, address="local", turncoat=turncoat)
    assert sorted(p.name for p in folder.iterdir()) == ["plan.json"], "a run folder was made"
    assert ray_study.main([str(folder), "--turncoat", turncoat]) == 2


def test_plans_that_cannot_run_are_refused_with_the_reason(tmp_path, monkeypatch):
    monkeypatch.setattr(ray_study, "import_ray", lambda: pytest.fail("Ray was reached"))
    with pytest.raises(StudyPlanError, match="not a study folder"):
        ray_study.run_study(tmp_path, turncoat="/bin/true")
    plan = {"format": "turncoat-study-plan-0", "name": "old", "runs": []}
    (tmp_path / "plan.json").write_text(json.dumps(plan))
    with pytest.raises(StudyPlanError, match="turncoat-study-plan-0"):
        ray_study.run_study(tmp_path, turncoat="/bin/true")
    run = {"id": "b", "kind": "train-traitors", "args": [], "deps": ["a"], "inputs": [], "cpus": 1, "steps": 1}
    plan = {"format": ray_study.PLAN_FORMAT, "name": "x", "runs": [run]}
    (tmp_path / "plan.json").write_text(json.dumps(plan))
    with pytest.raises(StudyPlanError, match="depends on a, which is not a run planned before it"):
        ray_study.run_study(tmp_path, turncoat="/bin/true")
    (tmp_path / "plan.json").write_text(json.dumps({**plan, "runs": []}))
    with pytest.raises(StudyPlanError, match="no turncoat binary"):
        ray_study.run_study(tmp_path / "plan.json", turncoat=str(tmp_path / "nowhere"))
    with pytest.raises(StudyPlanError, match="retries"):
        ray_study.run_study(tmp_path, turncoat="/bin/true", retries=-1)


def test_without_ray_the_error_says_how_to_install_it(monkeypatch):
    monkeypatch.setitem(__import__("sys").modules, "ray", None)
    with pytest.raises(SystemExit, match=r"pip install 'turncoat\[ray\]'"):
        ray_study.import_ray()


def test_markers_are_written_as_the_local_runner_reads_them(tmp_path):
    ray_study.write_outcome(tmp_path / "run", ray_study.outcome_of("run", False, 1.5, "boom"))
    assert json.loads((tmp_path / "run" / FAILED_MARKER).read_text()) == {
        "id": "run",
        "ok": False,
        "seconds": 1.5,
        "error": "boom",
    }
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == [FAILED_MARKER], "no temporary file left"


def test_a_node_without_the_binary_fails_the_run_with_the_reason(tmp_path):
    run = ray_study.PlannedRun("traitors/x", "train-traitors", ("train-traitors",), (), (), 1, 10)
    outcome = ray_study.execute_run(run, str(tmp_path), str(tmp_path / "no-turncoat"), 2)
    assert not outcome["ok"] and "cannot start" in outcome["error"] and "no-turncoat" in outcome["error"]
    assert json.loads((tmp_path / "traitors/x" / FAILED_MARKER).read_text()) == outcome
