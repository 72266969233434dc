"""Vectorised environments: ``n`` kernel environments stepped by one C call.

``VectorEnv`` holds ``n`` plain battles (every allied unit is an agent), ``VectorTraitorEnv``
``n`` Traitor MDPs (the traitors are the agents; victims' networks and RND run inside).
Both take the construction arguments of ``TurncoatEnv`` / ``TraitorEnv`` plus ``n``,
``seeds`` and ``threads``, and follow Gymnasium's vector API in shape::

    env = VectorEnv(1024, map="8m", seed=0)
    obs, infos = env.reset()
    actions = env.sample_actions(np.random.default_rng(0))
    obs, rewards, terminated, truncated, infos = env.step(actions)

- **Arrays, not dicts.** Observations are ``(n, agents, obs_size)`` float32, actions
  ``(n, agents)`` integers. Every agent is always present: a dead one has a zero
  observation and a mask that allows only no-op (action 0), SMAC's convention. Rewards are
  each environment's team reward, ``(n,)`` float32; ``terminated`` and ``truncated`` are
  ``(n,)`` bools. ``infos`` holds ``state`` ``(n, state_size)``, ``action_mask``
  ``(n, agents, n_actions)`` int8, ``outcome`` ``(n,)`` uint8 (0 running, 1 won, 2 lost,
  3 draw, 4 truncated), and ``final_obs``, ``final_state``, ``_final_obs``.
- **No copies.** The library writes straight into arrays allocated once; ``step`` and
  ``reset`` return those same arrays, which the next call overwrites. Copy what you keep.
- **Automatic reset, same step** (``gymnasium.vector.AutoresetMode.SAME_STEP``): when an
  environment's episode ends, the step returns that step's reward and done flags, the
  ended episode's last observations in ``infos["final_obs"]`` (and its state in
  ``infos["final_state"]``; rows where ``infos["_final_obs"]`` is False are stale), and the
  next episode's first observations, state and masks in the usual places. Every returned
  row is therefore a state to act in. ``metadata["autoreset_mode"]`` says so, as on
  Gymnasium's vector envs.
- **Seeds.** Environment ``k`` starts from ``seeds[k]`` (default ``seed + k``); its later
  episodes start from ``seeds[k] + e * n``. ``reset(seed=s)`` restarts every environment from
  ``s + k`` (or a sequence of ``n`` seeds); ``reset()`` restarts them from their construction
  seeds the first time and from each one's next seed after that.
- **Threads.** ``threads`` (default: every core; at most ``n`` and 64 are used, the count
  in ``self.threads``) share the environments in fixed contiguous chunks. Outputs are bit-identical for every thread count and equal to ``n``
  single environments stepped one by one.
- **Bad input.** Wrong shapes or dtypes raise ``ValueError``/``TypeError`` naming the
  argument; an action out of range, or not in its agent's mask, raises
  ``InvalidActionError`` naming the environment and the agent, and no environment moves.
"""

from __future__ import annotations

import ctypes
import operator
import os
from ctypes import byref, c_void_p

import numpy as np
from gymnasium import spaces

from . import _native, _native_vector
from ._native import check
from ._scenario import OBS_HIGH, OBS_LOW, STATE_HIGH, checked_seed, scenario
from ._shipped import victim_policy_blob
from .errors import InvalidActionError

try:  # gymnasium >= 1.1 names the autoreset modes
    from gymnasium.vector import AutoresetMode

    _SAME_STEP = AutoresetMode.SAME_STEP
except ImportError:  # pragma: no cover - gymnasium 1.0
    _SAME_STEP = "SameStep"

_U64 = np.uint64


def _count(value, name: str) -> int:
    """A positive integer argument, or a ValueError/TypeError naming it."""
    try:
        number = operator.index(value)
    except TypeError:
        raise TypeError(f"{name} must be an integer, got {type(value).__name__}") from None
    if number < 1:
        raise ValueError(f"{name} must be at least 1, got {number}")
    return number


def _seed_list(seeds, n: int, name: str) -> list[int]:
    try:
        values = [checked_seed(s) for s in seeds]
    except TypeError:
        raise TypeError(f"{name} must be a sequence of {n} integers") from None
    except ValueError as e:
        raise ValueError(f"{name}: {e}") from None
    if len(values) != n:
        raise ValueError(f"{name} must hold {n} seeds (one per environment), got {len(values)}")
    return values


class _Vector:
    """What both vector environments share; subclasses name the C functions."""

    _prefix: str  # "turncoat_vector_env" or "turncoat_vector_traitor_env"
    #: Gymnasium's key for how a vector env resets finished episodes.
    metadata = {"autoreset_mode": _SAME_STEP, "render_modes": []}

    def _init(self, handle: c_void_p, agent_prefix: str):
        self._handle = handle
        self._lib = _native_vector.lib()
        sizes = _native_vector.VectorSizes()
        self._call("sizes", byref(sizes))
        env = sizes.env
        self.num_envs = sizes.n_envs
        self.threads = sizes.threads
        self.sizes = {name: getattr(env, name) for name, _ in env._fields_}
        self.n_agents, self.obs_size, self.state_size, self.n_actions = (
            env.agents,
            env.obs_size,
            env.state_size,
            env.n_actions,
        )
        self.possible_agents = [f"{agent_prefix}_{i}" for i in range(env.agents)]
        self.single_observation_space = spaces.Box(
            OBS_LOW, OBS_HIGH, shape=(env.obs_size,), dtype=np.float32
        )
        self.single_action_space = spaces.Discrete(env.n_actions)
        self.single_state_space = spaces.Box(
            OBS_LOW, STATE_HIGH, shape=(env.state_size,), dtype=np.float32
        )
        n, a = self.num_envs, self.n_agents
        # The batched spaces, as Gymnasium's vector envs have them.
        self.observation_space = spaces.Box(
            OBS_LOW, OBS_HIGH, shape=(n, a, env.obs_size), dtype=np.float32
        )
        self.action_space = spaces.MultiDiscrete(np.full((n, a), env.n_actions))
        self.observations = np.zeros((n, a, env.obs_size), dtype=np.float32)
        self.states = np.zeros((n, env.state_size), dtype=np.float32)
        self.action_masks = np.zeros((n, a, env.n_actions), dtype=np.int8)
        self.rewards = np.zeros(n, dtype=np.float32)
        # The library writes bytes of 0 or 1, which numpy's bool is.
        self.terminated = np.zeros(n, dtype=np.bool_)
        self.truncated = np.zeros(n, dtype=np.bool_)
        self.outcomes = np.zeros(n, dtype=np.uint8)
        self.final_observations = np.zeros_like(self.observations)
        self.final_states = np.zeros_like(self.states)
        self._done = np.zeros(n, dtype=np.bool_)
        self._buffers = _native_vector.VectorBuffers()
        for field, array in (
            ("observations", self.observations),
            ("states", self.states),
            ("masks", self.action_masks),
            ("rewards", self.rewards),
            ("terminated", self.terminated),
            ("truncated", self.truncated),
            ("outcomes", self.outcomes),
            ("final_observations", self.final_observations),
            ("final_states", self.final_states),
        ):
            pointer_type = dict(self._buffers._fields_)[field]
            setattr(self._buffers, field, ctypes.cast(array.ctypes.data, pointer_type))
            setattr(self._buffers, f"{field}_len", array.size)
        self._buffers_address = ctypes.addressof(self._buffers)
        self._step_fn = self._fn("step")
        self.infos = {
            "state": self.states,
            "action_mask": self.action_masks,
            "outcome": self.outcomes,
            "final_obs": self.final_observations,
            "final_state": self.final_states,
            "_final_obs": self._done,
        }
        self._construction_seeds = [int(s) for s in self.episode_seeds()]
        self._reset_since_new = False
        # The arrays hold the state the environments were built in.
        self._reset_call(self._construction_seeds)

    # -- plumbing --------------------------------------------------------------------------

    def _fn(self, verb: str):
        return getattr(self._lib, f"{self._prefix}_{verb}")

    def _call(self, verb: str, *args) -> None:
        if self._handle is None:
            raise RuntimeError("the vector environment is closed")
        check(self._fn(verb)(self._handle, *args))

    def _reset_call(self, seeds: list[int] | None) -> None:
        if seeds is None:
            self._call("reset", None, 0, self._buffers_address)
        else:
            array, length = _native_vector.u64_array(seeds)
            self._call("reset", array, length, self._buffers_address)
        self._done[:] = False

    def _actions(self, actions) -> np.ndarray:
        """``actions`` as a C-contiguous ``(n, agents)`` uint8 array, or an exception naming
        the argument (and, for a value out of range, the environment and the agent)."""
        array = np.asarray(actions)
        expected = (self.num_envs, self.n_agents)
        if array.shape != expected:
            raise ValueError(
                f"actions must have shape {expected} (envs, agents), got {array.shape}"
            )
        if array.dtype == np.uint8:
            return np.ascontiguousarray(array)
        if not np.issubdtype(array.dtype, np.integer):
            raise TypeError(f"actions must be integers, got dtype {array.dtype}")
        bad = (array < 0) | (array >= self.n_actions)
        if bad.any():
            env, agent = (int(i) for i in np.argwhere(bad)[0])
            raise InvalidActionError(
                f"envs[{env}]: agent {agent}: action {int(array[env, agent])} is outside "
                f"0..{self.n_actions - 1}",
                4,
            )
        return np.ascontiguousarray(array, dtype=np.uint8)

    # -- the vector API ----------------------------------------------------------------------

    def reset(self, seed=None, options: dict | None = None):
        """Starts a new episode in every environment. ``seed``: an int (environment ``k``
        from ``seed + k``), a sequence of ``num_envs`` seeds, or None (the construction
        seeds the first time, then each environment's next seed). Returns
        ``(observations, infos)``."""
        if seed is None:
            seeds = None if self._reset_since_new else self._construction_seeds
        elif isinstance(seed, (int, np.integer)):
            base = checked_seed(seed)
            seeds = [(base + k) % 2**64 for k in range(self.num_envs)]
        else:
            seeds = _seed_list(seed, self.num_envs, "seed")
        self._reset_call(seeds)
        self._reset_since_new = True
        return self.observations, self.infos

    def step(self, actions):
        """Steps every environment with ``actions`` (``(num_envs, agents)`` integers; a dead
        agent's action must be 0). Returns ``(observations, rewards, terminated, truncated,
        infos)``, the arrays this object owns (overwritten by the next call)."""
        if self._handle is None:
            raise RuntimeError("the vector environment is closed")
        encoded = self._actions(actions)
        check(self._step_fn(self._handle, encoded.ctypes.data, encoded.size, self._buffers_address))
        np.logical_or(self.terminated, self.truncated, out=self._done)
        return self.observations, self.rewards, self.terminated, self.truncated, self.infos

    def sample_actions(self, rng: np.random.Generator) -> np.ndarray:
        """A uniformly random available action for every agent of every environment, as a
        ``(num_envs, agents)`` uint8 array (no-op for dead agents), drawn from the current
        masks in a few vectorised numpy operations."""
        # Available actions score in [1, 2), the others in [0, 1): the argmax is uniform
        # among the available ones.
        scores = rng.random(self.action_masks.shape, dtype=np.float32)
        scores += self.action_masks
        return scores.argmax(axis=-1).astype(np.uint8)

    def hashes(self) -> np.ndarray:
        """Each environment's snapshot hash (equal to a single environment's ``hash()`` in
        the same state)."""
        out = np.zeros(self.num_envs, dtype=_U64)
        self._call("hashes", out.ctypes.data, out.size)
        return out

    def episode_seeds(self) -> np.ndarray:
        """The seed each environment's current episode started from."""
        out = np.zeros(self.num_envs, dtype=_U64)
        self._call("seeds", out.ctypes.data, out.size)
        return out

    def close(self) -> None:
        """Frees the environments; later calls raise. Safe to call twice."""
        handle, self._handle = getattr(self, "_handle", None), None
        if handle is not None:
            self._fn("free")(handle)

    def __del__(self):
        self.close()


def _vector_args(n, seed, seeds, threads):
    """Checked ``n`` and ``threads`` (0 for every core), and the seeds as a (pointer,
    length) pair: NULL and 0 for the library's default ``seed + k``."""
    n = _count(n, "n")
    threads = 0 if threads is None else _count(threads, "threads")
    checked_seed(seed)
    if seeds is None:
        return n, threads, (None, 0)
    return n, threads, _native_vector.u64_array(_seed_list(seeds, n, "seeds"))


class VectorEnv(_Vector):
    """``n`` plain battles (``TurncoatEnv``'s arguments): every allied unit is an agent
    (``ally_<i>``), each environment's reward is the allies' SMAC reward."""

    _prefix = "turncoat_vector_env"

    def __init__(
        self,
        n: int,
        map: str | None = "6m",
        traitors: int = 0,
        seed: int = 0,
        *,
        victims: int | None = None,
        enemies: int | None = None,
        seeds=None,
        threads: int | None = None,
    ):
        self._handle = None
        n, threads, (array, length) = _vector_args(n, seed, seeds, threads)
        desc = scenario(map, victims, traitors, enemies, seed, "minus_r", 10.0, 0.99, "stop")
        handle = c_void_p()
        check(
            _native_vector.lib().turncoat_vector_env_new(
                byref(desc), n, array, length, threads, byref(handle)
            )
        )
        self._init(handle, "ally")


class VectorTraitorEnv(_Vector):
    """``n`` Traitor MDPs (``TraitorEnv``'s arguments): the traitors are the agents
    (``traitor_<i>``), each environment's reward is the traitors' reward of ``method``;
    ``victim_policy`` is a shipped victim's name, a blob's bytes or a blob file's path.
    The environments share the networks: each worker thread holds one copy (a few hundred
    KiB) and swaps its environments' episodes through it, so the weights stay in cache."""

    _prefix = "turncoat_vector_traitor_env"

    def __init__(
        self,
        n: int,
        map: str | None = "6m",
        traitors: int = 2,
        seed: int = 0,
        method: str = "minus_r",
        *,
        victims: int | None = None,
        enemies: int | None = None,
        beta: float = 10.0,
        gamma: float = 0.99,
        victim_policy: bytes | str | os.PathLike | None = None,
        victim_behaviour: str = "focus-fire",
        rnd_target: bytes | None = None,
        rnd_predictor: bytes | None = None,
        seeds=None,
        threads: int | None = None,
    ):
        self._handle = None
        n, threads, (array, length) = _vector_args(n, seed, seeds, threads)
        desc = scenario(
            map, victims, traitors, enemies, seed, method, beta, gamma, victim_behaviour
        )
        victim_blob = victim_policy_blob(victim_policy)
        blobs = [_native.u8_buffer(b) for b in (victim_blob, rnd_target, rnd_predictor)]
        handle = c_void_p()
        check(
            _native_vector.lib().turncoat_vector_traitor_env_new(
                byref(desc),
                n,
                array,
                length,
                threads,
                *(x for pair in blobs for x in pair),
                byref(handle),
            )
        )
        self._init(handle, "traitor")
        self.method = method


__all__ = ["VectorEnv", "VectorTraitorEnv"]
