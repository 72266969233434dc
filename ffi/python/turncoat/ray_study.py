"""Run a ``turncoat study`` plan on a Ray cluster.

    turncoat study --preset quick --plan-only --out /shared/study-quick
    python -m turncoat.ray_study /shared/study-quick --address auto

``plan.json`` (written by ``turncoat study --plan-only``) is the one definition of a study:
every run's ``turncoat`` arguments, the runs it depends on, the files it reads and the CPUs
it takes. This module submits each unfinished run as a Ray task with ``num_cpus`` set to
what the run declares; a task receives the outcomes of the runs it depends on as arguments,
so Ray starts it only once they have finished. A task does what the local runner
(``host-cli/src/study/runner.rs``) does for one run: it runs the binary with the study folder
as working directory, appends its output to the run folder's ``log.txt``, resumes a training
run from its ``checkpoint.json``, and writes the same ``done.json`` or ``failed.json`` marker
(``id``, ``ok``, ``seconds``, ``error``, ``made_by``) atomically. So a study started locally can be finished
on a cluster and the other way round: finished runs are skipped by both.

A run whose process exits non-zero is started again (resuming from its checkpoint) up to
``--retries`` times; a Ray worker that dies mid-run is retried by Ray as often. A run that
still fails gets ``failed.json``, the runs that depend on it are not started (their marker
says why), and the rest go on. At the end, ``turncoat study --resume DIR --summarise-only``
writes the summary, figures and report from the markers: the same files the local runner
writes.

The study folder must be on a filesystem every node sees at the same path, and the
``turncoat`` binary at the same path on every node (``--turncoat``).

Ray is an optional dependency (``pip install 'turncoat[ray]'``); it is imported only when a
study is submitted.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

# Names shared with the Rust side (host-cli/src/study/plan.rs, runner.rs, train/run/checkpoint.rs).
PLAN_FORMAT = "turncoat-study-plan-1"
PLAN_FILE = "plan.json"
DONE_MARKER = "done.json"
FAILED_MARKER = "failed.json"
CHECKPOINT_JSON = "checkpoint.json"
LOG_FILE = "log.txt"
# Kinds whose command takes `--resume RUN_FOLDER` when a checkpoint exists (runner.rs).
RESUMABLE_KINDS = frozenset({"train-traitors", "train-victims"})
# Lines of the log a failed run's marker keeps (runner.rs `tail(&log, 5)`).
ERROR_TAIL_LINES = 5
DEFAULT_RETRIES = 2


class StudyPlanError(Exception):
    """The plan cannot be run as it stands (nothing has been submitted)."""


@dataclass(frozen=True)
class PlannedRun:
    """One run of ``plan.json`` (the fields this executor reads)."""

    id: str
    kind: str
    args: tuple[str, ...]
    deps: tuple[str, ...]
    inputs: tuple[str, ...]
    cpus: int
    steps: int

    @classmethod
    def from_json(cls, entry: dict) -> "PlannedRun":
        try:
            return cls(
                id=str(entry["id"]),
                kind=str(entry["kind"]),
                args=tuple(str(a) for a in entry["args"]),
                deps=tuple(str(d) for d in entry["deps"]),
                inputs=tuple(str(i) for i in entry["inputs"]),
                cpus=int(entry["cpus"]),
                steps=int(entry["steps"]),
            )
        except (KeyError, TypeError, ValueError) as err:
            raise StudyPlanError(f"a run of the plan lacks or mistypes {err}: {entry!r:.200}") from err


@dataclass
class Study:
    """A study folder and its plan."""

    folder: Path
    name: str
    runs: list[PlannedRun] = field(default_factory=list)

    def run_folder(self, run: PlannedRun) -> Path:
        return self.folder / run.id


def load_study(plan_or_folder: str | os.PathLike) -> Study:
    """Reads a study folder's ``plan.json`` (or the plan file given), checking that ids are
    unique and every dependency is a run planned before its dependant."""
    path = Path(plan_or_folder).resolve()
    plan_path = path / PLAN_FILE if path.is_dir() else path
    if plan_path.name != PLAN_FILE:
        raise StudyPlanError(
            f"{plan_path} is not a study's {PLAN_FILE}: a plan lives in its study folder, as "
            f"`turncoat study --plan-only --out DIR` writes it"
        )
    try:
        plan = json.loads(plan_path.read_text())
    except FileNotFoundError as err:
        raise StudyPlanError(f"{path} is not a study folder (no {PLAN_FILE})") from err
    except (OSError, ValueError) as err:
        raise StudyPlanError(f"cannot read {plan_path}: {err}") from err
    if not isinstance(plan, dict) or plan.get("format") != PLAN_FORMAT:
        found = plan.get("format") if isinstance(plan, dict) else None
        raise StudyPlanError(f"{plan_path} is a plan of format {found!r}, this module reads {PLAN_FORMAT!r}")
    runs = [PlannedRun.from_json(entry) for entry in plan.get("runs", [])]
    seen: set[str] = set()
    for run in runs:
        if run.id in seen:
            raise StudyPlanError(f"run {run.id} is planned twice")
        for dep in run.deps:
            if dep not in seen:
                raise StudyPlanError(f"run {run.id} depends on {dep}, which is not a run planned before it")
        if run.cpus < 1:
            raise StudyPlanError(f"run {run.id} declares {run.cpus} CPUs")
        seen.add(run.id)
    return Study(folder=plan_path.parent, name=str(plan.get("name", "")), runs=runs)


def read_marker(folder: Path, marker: str) -> dict | None:
    """The outcome a run folder's marker records, if the marker exists."""
    path = folder / marker
    if not path.is_file():
        return None
    return json.loads(path.read_text())


def write_atomic(path: Path, text: str) -> None:
    """Replaces ``path`` by ``text`` as the Rust side does: ``NAME.tmp``, flushed, renamed."""
    temp = path.with_name(path.name + ".tmp")
    with open(temp, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(temp, path)


def write_outcome(folder: Path, outcome: dict) -> None:
    """Writes a run's marker: ``done.json`` for a success, ``failed.json`` otherwise."""
    folder.mkdir(parents=True, exist_ok=True)
    marker = DONE_MARKER if outcome["ok"] else FAILED_MARKER
    write_atomic(folder / marker, json.dumps(outcome, indent=2))


def made_by(turncoat: str) -> dict | None:
    """What made a run here: the binary's commit and version and this worker's machine, as the
    local runner records them (``turncoat made-by``); None when the binary cannot say."""
    try:
        out = subprocess.run([turncoat, "made-by"], capture_output=True, text=True, timeout=60)
        return json.loads(out.stdout) if out.returncode == 0 else None
    except (OSError, ValueError, subprocess.TimeoutExpired):
        return None


def outcome_of(run_id: str, ok: bool, seconds: float, error: str = "") -> dict:
    """A marker's fields (runner.rs ``RunOutcome``)."""
    return {"id": run_id, "ok": ok, "seconds": seconds, "error": error}


def run_arguments(study_folder: Path, run: PlannedRun) -> list[str]:
    """The run's arguments, resuming from its checkpoint when one exists (runner.rs ``arguments``)."""
    args = list(run.args)
    if run.kind in RESUMABLE_KINDS and (study_folder / run.id / CHECKPOINT_JSON).is_file():
        args += ["--resume", run.id]
    return args


def log_tail(path: Path, lines: int = ERROR_TAIL_LINES) -> str:
    try:
        text = path.read_text(errors="replace")
    except OSError:
        return ""
    return "\n".join(text.splitlines()[-lines:])


def _die_with_parent() -> Callable[[], None] | None:
    """What a child runs before exec so that it is killed when the Ray worker that started it
    dies (Linux ``PR_SET_PDEATHSIG``): a retried task then never races an orphan of its first
    attempt in the same run folder. libc is loaded here, in the parent: the child between
    fork and exec only makes the call."""
    if not sys.platform.startswith("linux"):
        return None
    import ctypes

    prctl = ctypes.CDLL(None, use_errno=True).prctl
    pr_set_pdeathsig = 1

    def arm() -> None:
        prctl(pr_set_pdeathsig, signal.SIGKILL)

    return arm


def execute_run(run: PlannedRun, study_folder: str, turncoat: str, retries: int, *dep_outcomes: dict) -> dict:
    """One run, as a Ray task executes it (the body of runner.rs for one run): skipped with a
    ``failed.json`` when a dependency failed, else the binary up to ``1 + retries`` times,
    each resuming from the checkpoint the last one left; the marker is written last."""
    folder = Path(study_folder) / run.id
    folder.mkdir(parents=True, exist_ok=True)
    failed_dep = next((o for o in dep_outcomes if not o["ok"]), None)
    if failed_dep is not None:
        outcome = outcome_of(run.id, False, 0.0, f"not run: {failed_dep['id']} failed")
        write_outcome(folder, outcome)
        return outcome
    done = read_marker(folder, DONE_MARKER)
    if done is not None:
        # Finished by another executor meanwhile, or by this task before Ray retried it.
        return done
    (folder / FAILED_MARKER).unlink(missing_ok=True)
    log = folder / LOG_FILE
    arm = _die_with_parent()
    started = time.monotonic()
    code = None
    for attempt in range(1 + retries):
        with open(log, "ab") as out:
            if attempt > 0:
                out.write(f"ray_study: attempt {attempt + 1} of {1 + retries} (the last exited with {code})\n".encode())
                out.flush()
            try:
                code = subprocess.call(
                    [turncoat, *run_arguments(Path(study_folder), run)],
                    cwd=study_folder,
                    stdin=subprocess.DEVNULL,
                    stdout=out,
                    stderr=subprocess.STDOUT,
                    preexec_fn=arm,
                )
            except OSError as err:
                # The same on every attempt (no binary at that path on this node): not retried.
                error = f"cannot start {turncoat} on {platform.node()}: {err}"
                outcome = outcome_of(run.id, False, time.monotonic() - started, error)
                write_outcome(folder, outcome)
                return outcome
        if code == 0:
            break
    seconds = time.monotonic() - started
    outcome = outcome_of(run.id, code == 0, seconds, "" if code == 0 else log_tail(log))
    provenance = made_by(turncoat)
    if provenance is not None:
        outcome["made_by"] = provenance
    write_outcome(folder, outcome)
    if outcome["ok"]:
        drop_replay(folder)
    return outcome


def drop_replay(folder: Path) -> None:
    """Deletes a finished run's replay buffer file (``replay-<steps>.bin``, up to hundreds of MB),
    as runner.rs does: it would only continue the run past its budget."""
    for path in folder.glob("replay-*.bin*"):
        path.unlink(missing_ok=True)


def check_inputs(study: Study, turncoat: str) -> None:
    """Refuses a plan with a missing input, by the binary's own rule (``Plan::check_inputs``:
    an input is made by a planned run, is a file in the study folder, or is a shipped
    victim's name): ``turncoat study --resume DIR --plan-only`` checks and runs nothing."""
    result = subprocess.run(
        [turncoat, "study", "--resume", str(study.folder), "--plan-only"],
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
    )
    if result.returncode != 0:
        raise StudyPlanError(result.stderr.strip() or f"{turncoat} exited with {result.returncode}")


def find_turncoat(given: str | None) -> str:
    """The absolute path of the ``turncoat`` binary (workers run it from the study folder)."""
    found = given or os.environ.get("TURNCOAT_BIN") or shutil.which("turncoat")
    if not found or not Path(found).is_file():
        raise StudyPlanError(
            f"no turncoat binary at {found!r}: pass --turncoat PATH (the same path on every node) "
            "or put turncoat on PATH"
        )
    return str(Path(found).resolve())


def import_ray():
    try:
        import ray
    except ImportError as err:
        raise SystemExit(
            "turncoat.ray_study needs Ray: pip install 'turncoat[ray]' (or pip install 'ray[default]')"
        ) from err
    return ray


def _init_ray(ray, address: str, num_cpus: int | None) -> bool:
    """Connects to (or starts) Ray; whether this call did, so it is to shut down. A caller
    that has called ``ray.init`` itself keeps its instance, whatever ``address`` says."""
    if ray.is_initialized():
        return False
    if address == "local":
        ray.init(address="local", num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)
        return True
    try:
        ray.init(address=address, log_to_driver=False)
        return True
    except ConnectionError as err:
        raise SystemExit(
            f"cannot reach a Ray cluster at --address {address}: {err}. Start one (`ray start --head`) "
            "or use --address local for a Ray instance of this machine alone"
        ) from err


def submit_and_wait(
    study: Study, turncoat: str, retries: int, address: str, num_cpus: int | None, say: Callable[[str], None]
) -> dict[str, dict]:
    """Submits every unfinished run and waits for all; returns every run's outcome."""
    outcomes: dict[str, dict] = {}
    for run in study.runs:
        done = read_marker(study.run_folder(run), DONE_MARKER)
        if done is not None:
            outcomes[run.id] = done
    left = [run for run in study.runs if run.id not in outcomes]
    if not left:
        say(f"study {study.name}: every run of {study.folder} has finished")
        return outcomes
    ray = import_ray()
    if __name__ != "__main__":
        # Ship this module's code with the task, so workers need Ray, not the turncoat package.
        ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    owned = _init_ray(ray, address, num_cpus)
    try:
        task = ray.remote(execute_run)
        refs = {}
        for run in left:
            dep_args = [refs.get(dep, outcomes.get(dep)) for dep in run.deps]
            refs[run.id] = task.options(num_cpus=run.cpus, max_retries=retries, name=run.id).remote(
                run, str(study.folder), turncoat, retries, *dep_args
            )
        say(
            f"study {study.name}: submitted {len(left)} runs ({len(outcomes)} already finished) "
            f"to Ray at {address}; outputs in {study.folder}"
        )
        id_of = {ref: run_id for run_id, ref in refs.items()}
        crashed: dict[str, str] = {}
        pending = list(refs.values())
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for ref in ready:
                run_id = id_of[ref]
                try:
                    outcome = ray.get(ref)
                except ray.exceptions.RayError as err:
                    # The task never returned (its worker died more often than Ray retries, or
                    # a dependency did): decided below, in plan order.
                    last = (str(err).strip().splitlines() or [""])[-1]
                    crashed[run_id] = f"{type(err).__name__}: {last}"
                    continue
                outcomes[run_id] = outcome
                say(_line(outcome))
    finally:
        if owned:
            ray.shutdown()
    for run in study.runs:
        if run.id not in crashed:
            continue
        failed_dep = next((d for d in run.deps if not outcomes[d]["ok"]), None)
        if failed_dep is not None:
            outcome = outcome_of(run.id, False, 0.0, f"not run: {failed_dep} failed")
        else:
            outcome = outcome_of(run.id, False, 0.0, f"ray: {crashed[run.id]}")
        write_outcome(study.run_folder(run), outcome)
        outcomes[run.id] = outcome
        say(_line(outcome))
    return outcomes


def _line(outcome: dict) -> str:
    if outcome["ok"]:
        return f"finished {outcome['id']} in {outcome['seconds']:.0f} s"
    if outcome["error"].startswith("not run:"):
        return f"skipped {outcome['id']}: {outcome['error'][len('not run: '):]}"
    last = outcome["error"].splitlines()[-1:] or [""]
    return f"FAILED {outcome['id']}: {last[0]}"


def summarise(study: Study, turncoat: str) -> int:
    """``turncoat study --resume DIR --summarise-only``: the summary, figures and report the
    local runner writes; its exit status (non-zero when a run failed)."""
    return subprocess.call(
        [turncoat, "study", "--resume", str(study.folder), "--summarise-only"], stdin=subprocess.DEVNULL
    )


def run_study(
    plan_or_folder: str | os.PathLike,
    *,
    address: str = "auto",
    turncoat: str | None = None,
    retries: int = DEFAULT_RETRIES,
    num_cpus: int | None = None,
    say: Callable[[str], None] = print,
) -> int:
    """Runs a study's unfinished runs on Ray and writes its summary; returns the exit status
    (0 when every run finished and the summary was written). Raises ``StudyPlanError``
    before anything is submitted when the plan cannot run."""
    if retries < 0:
        raise StudyPlanError(f"--retries must be >= 0, not {retries}")
    study = load_study(plan_or_folder)
    binary = find_turncoat(turncoat)
    check_inputs(study, binary)
    outcomes = submit_and_wait(study, binary, retries, address, num_cpus, say)
    status = summarise(study, binary)
    failed = [o["id"] for o in outcomes.values() if not o["ok"]]
    if failed:
        say(f"{len(failed)} run(s) failed: {', '.join(failed)}")
    return status


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m turncoat.ray_study",
        description="Run a turncoat study plan (turncoat study --plan-only --out DIR) on Ray.",
    )
    parser.add_argument("plan", help="the study folder, or its plan.json")
    parser.add_argument(
        "--address",
        default="auto",
        help="'auto' (the running cluster, e.g. after `ray start --head`), 'local' (a Ray instance of "
        "this process alone) or a cluster address such as HOST:6379 (default: auto)",
    )
    parser.add_argument("--turncoat", help="the turncoat binary, the same path on every node (default: on PATH)")
    parser.add_argument(
        "--retries",
        type=int,
        default=DEFAULT_RETRIES,
        help=f"times a failed run is started again before it counts as failed (default {DEFAULT_RETRIES})",
    )
    parser.add_argument("--num-cpus", type=int, help="with --address local: CPUs of the local instance")
    args = parser.parse_args(argv)
    try:
        return run_study(
            args.plan, address=args.address, turncoat=args.turncoat, retries=args.retries, num_cpus=args.num_cpus
        )
    except StudyPlanError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
