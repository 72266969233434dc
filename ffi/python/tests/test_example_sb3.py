"""examples/train_traitors_sb3.py, for a few hundred steps: the Stable-Baselines3 route
(SuperSuit vector, MaskablePPO) runs end to end, never sends a masked-out action (the env
would raise), hands MaskablePPO the env's own masks, and is reproducible from its seed.

Skipped where Stable-Baselines3 is not installed (CI does not install torch; the example's
requirements are examples/requirements-sb3.txt, docs/EXAMPLES.md)."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

for module in ("torch", "stable_baselines3", "sb3_contrib", "supersuit"):
    pytest.importorskip(module)

EXAMPLE = Path(__file__).resolve().parents[3] / "examples" / "train_traitors_sb3.py"
# 2 envs x 2 traitors x 64 steps = 256 samples per rollout, 2 rollouts: 256 env steps.
TINY = ["--env-steps", "256", "--envs", "2", "--n-steps", "64", "--batch-size", "64",
        "--epochs", "1", "--eval-episodes", "3", "--print-every", "128"]


@pytest.fixture(scope="module")
def example():
    spec = importlib.util.spec_from_file_location("train_traitors_sb3", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_runs_end_to_end_and_repeats_from_its_seed(example, tmp_path):
    first = example.main([*TINY, "--out", str(tmp_path)])
    assert first["env_steps"] == 256
    # Every policy played every test episode to an end.
    for result in first["evaluation"].values():
        assert sum(result["outcomes"].values()) == 3
        assert "running" not in result["outcomes"]
    assert sum(first["training_episodes"].values()) > 0
    assert (tmp_path / "results.json").is_file()
    assert (tmp_path / "traitors-maskable-ppo.zip").is_file()
    second = example.main(TINY)
    for key in ("training_episodes", "curve", "evaluation"):
        assert first[key] == second[key]


def test_masks_are_the_envs_masks(example):
    """The vector's masks, entry by entry, are those of bare envs replaying the same actions
    (copy k of SuperSuit's vector starts from seed + k)."""
    args = example.parse_args(TINY)
    vec = example.training_vector(args)
    vec.reset()
    bare = [example.make_env(args, 0) for _ in range(args.envs)]
    observations = [env.reset(seed=args.seed + k)[0] for k, env in enumerate(bare)]
    agents = bare[0].possible_agents
    rng = np.random.default_rng(3)
    saw_dead = False
    for _ in range(150):
        masks = np.stack(vec.env_method("action_masks"))
        expected = np.concatenate(
            [[observations[k][a]["action_mask"] for a in agents] for k in range(args.envs)]
        ).astype(bool)
        np.testing.assert_array_equal(masks, expected)
        saw_dead |= bool((masks.sum(axis=1) == 1).any())
        actions = np.array([rng.choice(np.flatnonzero(m)) for m in masks])
        vec.step(actions)
        for k, env in enumerate(bare):
            step = {a: int(actions[k * len(agents) + i]) for i, a in enumerate(agents)}
            observations[k], *_ = env.step(step)
            if not env.agents:
                observations[k], _ = env.reset()
    assert vec.has_attr("action_masks")
    assert saw_dead  # a traitor died and kept its no-op-only mask
    vec.close()


def test_bad_arguments_are_refused(example):
    with pytest.raises(SystemExit) as exit_info:
        example.parse_args(["--env-steps", "0"])
    assert exit_info.value.code == 2
