"""The shipped victims ride inside the library: ``victim_policy="qmix-6m"`` runs the same
network as the bytes of ``assets/victims/qmix-6m.blob``, read here from the repository, and
a name that is no shipped victim is refused with the list of those there are."""

import pickle
from pathlib import Path

import numpy as np
import pytest

import turncoat
from turncoat import TraitorEnv
from turncoat.vector import VectorTraitorEnv

from conftest import sample_masked
from test_determinism import run_episode

VICTIMS = Path(__file__).resolve().parents[3] / "assets" / "victims"
QMIX_6M = VICTIMS / "qmix-6m.blob"


def test_the_names_are_the_blobs_in_assets_and_each_holds_its_files_bytes():
    names = turncoat.shipped_victims()
    assert sorted(names) == sorted(p.stem for p in VICTIMS.glob("*.blob"))
    assert names[0] == "qmix-6m" and len(names) == 11
    for name in names:
        assert turncoat.shipped_victim(name) == (VICTIMS / f"{name}.blob").read_bytes(), name


def test_a_name_plays_the_same_episode_as_the_files_bytes():
    by_name = TraitorEnv("6m", traitors=2, seed=0, victim_policy="qmix-6m")
    by_bytes = TraitorEnv("6m", traitors=2, seed=0, victim_policy=QMIX_6M.read_bytes())
    scripted = TraitorEnv("6m", traitors=2, seed=0)
    trace = run_episode(by_name, seed=11, action_seed=3)
    assert len(trace) > 5
    assert any(rewards and any(rewards.values()) for _, _, rewards, *_ in trace)
    assert trace == run_episode(by_bytes, seed=11, action_seed=3)
    # The network, not the scripted victims, played: they would play another episode.
    assert trace != run_episode(scripted, seed=11, action_seed=3)


def test_a_path_as_str_or_path_is_read(tmp_path):
    expected = run_episode(TraitorEnv("6m", victim_policy="qmix-6m"), seed=2, action_seed=1)
    copy = tmp_path / "victims.blob"
    copy.write_bytes(QMIX_6M.read_bytes())
    assert run_episode(TraitorEnv("6m", victim_policy=copy), seed=2, action_seed=1) == expected
    assert run_episode(TraitorEnv("6m", victim_policy=str(copy)), seed=2, action_seed=1) == expected


def test_an_existing_file_wins_over_a_shipped_name(tmp_path, monkeypatch):
    # A file called qmix-6m holding the 8m network is read, as on the command line: it does
    # not fit 6m, which proves the file and not the shipped victim was used.
    (tmp_path / "qmix-6m").write_bytes((VICTIMS / "qmix-8m.blob").read_bytes())
    monkeypatch.chdir(tmp_path)
    with pytest.raises(turncoat.BlobMismatchError):
        TraitorEnv("6m", victim_policy="qmix-6m")


def test_an_unknown_name_is_a_value_error_listing_the_shipped_victims():
    with pytest.raises(ValueError, match="'qmix-9m' is neither a file nor a shipped victim") as caught:
        TraitorEnv("6m", victim_policy="qmix-9m")
    assert "qmix-6m, vdn-6m, mappo-6m" in str(caught.value)
    assert all(name in str(caught.value) for name in turncoat.shipped_victims())
    with pytest.raises(ValueError, match="shipped victims: qmix-6m"):
        VectorTraitorEnv(2, victim_policy="")
    with pytest.raises(turncoat.InvalidArgumentError, match="no shipped victim is named \"QMIX-6M\""):
        turncoat.shipped_victim("QMIX-6M")


def test_a_victim_policy_of_another_type_is_a_type_error():
    for wrong in (6, 1.5, object()):
        with pytest.raises(TypeError, match="victim_policy must be a weight blob"):
            TraitorEnv("6m", victim_policy=wrong)
    with pytest.raises(TypeError, match="name is a str"):
        turncoat.shipped_victim(b"qmix-6m")


def test_a_network_of_the_wrong_map_is_refused_by_name():
    with pytest.raises(turncoat.BlobMismatchError):
        TraitorEnv("6m", victim_policy="qmix-8m")


def test_an_env_built_by_name_pickles_and_continues():
    env = TraitorEnv("6m", traitors=2, seed=0, victim_policy="qmix-6m")
    rng = np.random.default_rng(0)
    _, infos = env.reset(seed=4)
    env.step({a: sample_masked(rng, infos[a]["action_mask"]) for a in env.agents})
    copy = pickle.loads(pickle.dumps(env))
    assert copy.hash() == env.hash()
    assert run_episode(copy, seed=5, action_seed=2) == run_episode(env, seed=5, action_seed=2)


def test_the_vector_env_takes_a_name_as_the_files_bytes():
    def trace(victim_policy):
        env = VectorTraitorEnv(3, map="8m", seed=7, threads=1, victim_policy=victim_policy)
        rng = np.random.default_rng(5)
        obs, _ = env.reset()
        steps = [obs.copy()]
        for _ in range(30):
            obs, rewards, terminated, truncated, _ = env.step(env.sample_actions(rng))
            steps += [obs.copy(), rewards.copy(), terminated.copy(), truncated.copy()]
        return steps, env.hashes().tolist()

    by_name = trace("qmix-8m")
    by_bytes = trace((VICTIMS / "qmix-8m.blob").read_bytes())
    scripted = trace(None)
    assert by_name[1] == by_bytes[1] and by_name[1] != scripted[1]
    assert all(np.array_equal(a, b) for a, b in zip(by_name[0], by_bytes[0]))
