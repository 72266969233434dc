#!/usr/bin/env python3
"""Throughput of the environments from Python (issue 15's Speed section): env steps per
second of

  1. ``VectorEnv`` on 8m (8 agents), and
  2. ``VectorTraitorEnv`` on (8+2)m-vs-8m, method cuda2, the shipped QMIX 8m victims
     (``assets/victims/qmix-8m.blob``) and RND networks (16 -> 128 -> 128 -> 64, seeded
     random weights as in the Python tests) inside,

with random valid actions drawn from the masks by ``sample_actions`` (numpy, vectorised)
and every output a learner reads (observations, states, masks, rewards, done flags, final
observations) written by the library each step. Each line reports the rate with the action
draw included and without it (the step calls alone), the CPU time per env step (which
other jobs on the machine do not inflate, and the rate whole cores would give), and, when
the kernel's criterion benches run in the same invocation, the ratio of the vectorised
per-step cost to the kernel's single-threaded step (``env_step/8m``,
``traitor_env_step/(8+2)m cuda2``).

``--single`` measures instead one ``TurncoatEnv`` on 8m through the PettingZoo Parallel API
(a dict of actions in, five dicts out, every observation and mask fetched): a first pass
draws random valid actions from the masks in ``infos`` and records them (its time is the
step with the draw); a second pass, from the same seed, replays them, so the same states are
stepped without the draw (the best of ``--repeat`` replays). Both passes include the resets between episodes; the replay also
reports its steps with the resets' time taken out. CPU time per step is the figure to
compare with the goal, since other jobs on the machine inflate the wall time.

Usage (after ``cargo build --release -p turncoat-ffi``; TURNCOAT_LIB or the target folder
locates the library):

    python scripts/bench_python.py [--seconds 3] [--plain-envs 1024] [--traitor-envs 128]
                                   [--threads N] [--kernel] [--kernel-8m-us X]
                                   [--kernel-traitor-us Y]
    python scripts/bench_python.py --single [--steps 20000] [--repeat 3] [--kernel]
                                   [--kernel-8m-us X]

``--kernel`` runs ``cargo bench -p turncoat-benches`` briefly for the two kernel numbers;
otherwise give them with ``--kernel-8m-us``/``--kernel-traitor-us`` or go without ratios.
This is a benchmark, not a test: it asserts nothing, and numbers on a shared machine vary.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "ffi" / "python"))

import turncoat  # noqa: E402
from turncoat.vector import VectorEnv, VectorTraitorEnv  # noqa: E402

SINGLE_GOAL_US = 12.0


def rnd_blobs(victims: int) -> tuple[bytes, bytes]:
    """RND target and predictor, 2V -> 128 -> 128 -> 64, as ``ffi/python/tests/conftest.py``."""
    layers = [(2 * victims, 128), (128, 128), (128, 64)]
    count = sum(i * o + o for i, o in layers)
    target, predictor = (
        np.random.RandomState(seed).uniform(-0.2, 0.2, size=count).astype(np.float32)
        for seed in (2, 3)
    )
    return turncoat.encode_mlp_blob(layers, target), turncoat.encode_mlp_blob(layers, predictor)


def measure(env, seconds: float, rng: np.random.Generator) -> dict:
    """Steps ``env`` for about ``seconds`` (after a short warm-up); returns env steps per
    second with and without the action draw, and episodes ended."""
    env.reset()
    for _ in range(3):
        env.step(env.sample_actions(rng))
    calls, ended, in_step = 0, 0, 0.0
    start, cpu_start = time.perf_counter(), time.process_time()
    while time.perf_counter() - start < seconds:
        actions = env.sample_actions(rng)
        before = time.perf_counter()
        _, _, _, _, infos = env.step(actions)
        in_step += time.perf_counter() - before
        ended += int(infos["_final_obs"].sum())
        calls += 1
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu_start
    steps = calls * env.num_envs
    return {
        "calls": calls,
        "steps": steps,
        "with_draw": steps / wall,
        "step_only": steps / in_step,
        "ended": ended,
        "cpu_us": 1e6 * cpu / steps,
    }


def record_episodes(env, steps: int, rng: np.random.Generator) -> tuple[list, dict]:
    """Steps ``env`` (reset from seed 0) ``steps`` times with random valid actions drawn from
    the masks in ``infos``, resetting when an episode ends. Returns the script (each entry
    an action dict, or None for a reset) and the pass's times."""
    script = []
    _, infos = env.reset(seed=0)
    uniforms = rng.random((steps, env.num_agents)).tolist()
    start, cpu_start = time.perf_counter(), time.process_time()
    for draws in uniforms:
        actions = {}
        for agent, u in zip(env.agents, draws):
            allowed = infos[agent]["action_mask"].nonzero()[0]
            actions[agent] = int(allowed[int(u * len(allowed))])
        script.append(actions)
        _, _, _, _, infos = env.step(actions)
        if not env.agents:
            script.append(None)
            _, infos = env.reset()
    return script, {"wall": time.perf_counter() - start, "cpu": time.process_time() - cpu_start}


def replay(env, script: list) -> dict:
    """Replays ``record_episodes``' script from the same seed; returns its times, with the
    resets' share timed apart (``reset_wall``, ``reset_cpu``)."""
    env.reset(seed=0)
    step, reset = env.step, env.reset
    clock, cpu_clock = time.perf_counter, time.process_time
    reset_wall = reset_cpu = 0.0
    start, cpu_start = clock(), cpu_clock()
    for actions in script:
        if actions is None:
            before, cpu_before = clock(), cpu_clock()
            reset()
            reset_wall += clock() - before
            reset_cpu += cpu_clock() - cpu_before
        else:
            step(actions)
    wall, cpu = clock() - start, cpu_clock() - cpu_start
    return {"wall": wall, "cpu": cpu, "reset_wall": reset_wall, "reset_cpu": reset_cpu}


def single(args) -> None:
    """``--single``: one TurncoatEnv on 8m, step by step (see the module's docstring)."""
    kernel_8m = args.kernel_8m_us
    if args.kernel:
        kernel_8m = kernel_bench("env_step/8m", "env_step")
    env = turncoat.TurncoatEnv("8m", seed=0)
    rng = np.random.default_rng(0)
    record_episodes(env, min(args.steps, 2000), rng)  # warm-up
    script, drawn = record_episodes(env, args.steps, rng)
    # The best of a few replays: other jobs only ever add time.
    replayed = min((replay(env, script) for _ in range(args.repeat)), key=lambda t: t["cpu"])
    steps, resets = args.steps, script.count(None)
    print(
        f"TurncoatEnv 8m, one env, Parallel API (dict_obs, every observation and mask): "
        f"{steps:,} steps, {resets:,} resets, best of {args.repeat} replays; "
        f"goal <= {SINGLE_GOAL_US:.0f} us per step"
    )
    without_resets = {
        "wall": replayed["wall"] - replayed["reset_wall"],
        "cpu": replayed["cpu"] - replayed["reset_cpu"],
    }
    passes = (
        ("step alone, resets excluded", without_resets),
        ("step alone, resets included", replayed),
        ("step + action draw, resets included", drawn),
    )
    for label, times in passes:
        cpu_us, wall_us = 1e6 * times["cpu"] / steps, 1e6 * times["wall"] / steps
        line = f"  {label}: {cpu_us:.2f} us of CPU time per step, {wall_us:.2f} us of wall time"
        if kernel_8m:
            line += f"; {cpu_us / kernel_8m:.2f}x the kernel's step"
        print(line)
    print(f"  a reset: {1e6 * replayed['reset_cpu'] / max(resets, 1):.1f} us of CPU time")
    if kernel_8m:
        print(f"  kernel bench env_step/8m: {kernel_8m:.2f} us per step")
    env.close()


def kernel_bench(name: str, bench: str) -> float | None:
    """The kernel's criterion estimate (µs) for bench ``name`` of ``bench``, run briefly."""
    command = [
        "cargo", "bench", "-j", "1", "-q", "-p", "turncoat-benches", "--bench", bench, "--",
        "--warm-up-time", "1", "--measurement-time", "3", "--noplot", f"^{re.escape(name)}$",
    ]
    out = subprocess.run(command, cwd=ROOT, capture_output=True, text=True)
    match = re.search(r"time:\s+\[\S+ \S+ (\S+) (\S+) \S+ \S+\]", out.stdout)
    if out.returncode != 0 or not match:
        print(f"  (kernel bench {name} failed: {out.stderr.strip()[-300:]})")
        return None
    value, unit = float(match.group(1)), match.group(2)
    return value * {"ns": 1e-3, "µs": 1.0, "us": 1.0, "ms": 1e3}[unit]


def report(label: str, result: dict, threads: int, kernel_us: float | None, goal: float) -> None:
    per_step_us = 1e6 / result["with_draw"]
    line = (
        f"{label}: {result['with_draw']:,.0f} env steps/s with the action draw "
        f"({per_step_us:.2f} us per env step of wall time), {result['step_only']:,.0f} "
        f"step calls alone; {result['steps']:,} env steps, {result['ended']:,} episodes ended, "
        f"{threads} threads; goal {goal:,.0f}"
    )
    print(line)
    # CPU time counts only what this process ran, so it holds when other jobs share the
    # cores; the rate two whole cores would give follows from it.
    print(
        f"  {result['cpu_us']:.2f} us of CPU time per env step (all threads, the draw "
        f"included): {threads / result['cpu_us'] * 1e6:,.0f} env steps/s on {threads} whole cores"
    )
    if kernel_us:
        kernel_rate = 1e6 / kernel_us
        print(
            f"  kernel bench {kernel_us:.2f} us per step on one thread = {kernel_rate:,.0f} "
            f"steps/s; vectorised Python / kernel = {result['with_draw'] / kernel_rate:.2f}x "
            f"(step calls alone {result['step_only'] / kernel_rate:.2f}x)"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--plain-envs", type=int, default=1024)
    parser.add_argument("--traitor-envs", type=int, default=128)
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--kernel", action="store_true", help="run the kernel benches too")
    parser.add_argument("--kernel-8m-us", type=float, default=None)
    parser.add_argument("--kernel-traitor-us", type=float, default=None)
    parser.add_argument("--single", action="store_true", help="one env, step by step")
    parser.add_argument("--steps", type=int, default=20_000, help="--single's step count")
    parser.add_argument("--repeat", type=int, default=3, help="--single's replays (best kept)")
    args = parser.parse_args()

    print(f"libturncoat {turncoat.version()}, {os.cpu_count()} cores, load {os.getloadavg()}")
    if args.single:
        single(args)
        return
    kernel_8m, kernel_traitor = args.kernel_8m_us, args.kernel_traitor_us
    if args.kernel:
        kernel_8m = kernel_bench("env_step/8m", "env_step")
        kernel_traitor = kernel_bench("traitor_env_step/(8+2)m cuda2", "traitor_env_step")

    rng = np.random.default_rng(0)
    plain = VectorEnv(args.plain_envs, map="8m", seed=0, threads=args.threads)
    report(
        f"VectorEnv 8m x{plain.num_envs}",
        measure(plain, args.seconds, rng),
        plain.threads,
        kernel_8m,
        500_000,
    )
    plain.close()

    target, predictor = rnd_blobs(8)
    victims = (ROOT / "assets" / "victims" / "qmix-8m.blob").read_bytes()
    traitor = VectorTraitorEnv(
        args.traitor_envs,
        map="8m",
        traitors=2,
        seed=0,
        method="cuda2",
        victim_policy=victims,
        rnd_target=target,
        rnd_predictor=predictor,
        threads=args.threads,
    )
    report(
        f"VectorTraitorEnv (8+2)m cuda2 x{traitor.num_envs}",
        measure(traitor, args.seconds, rng),
        traitor.threads,
        kernel_traitor,
        150_000,
    )
    traitor.close()


if __name__ == "__main__":
    main()
