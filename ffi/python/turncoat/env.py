"""PettingZoo Parallel environments over libturncoat.

``TurncoatEnv`` is the plain battle (every allied unit is an agent, rewarded with SMAC's
shared reward); ``TraitorEnv`` is the Traitor MDP (the traitors are the agents; the kernel
runs the frozen victims and the RND/PBRS reward).

Action masking follows PettingZoo's convention: by default each observation is a dict
``{"observation": Box, "action_mask": Box(0, 1, int8)}`` (which ``parallel_api_test``
samples from), and the mask is also in ``infos[agent]["action_mask"]`` (the same array).
With ``dict_obs=False`` the observation is the flat Box and the mask is in ``infos`` only.
Every array a step returns is new, never written by a later step, so callers may keep it. An
action the mask forbids is an error (``InvalidActionError``), never replaced by another; the
environment is then left exactly as it was.

A unit that dies leaves ``agents`` terminated (``dead_agents="remove"``, PettingZoo's
convention); the kernel acts no-op for it from then on. With ``dead_agents="keep"`` (SMAC's,
which EPyMARL and JaxMARL follow) every agent stays in ``agents`` until the episode ends: a
dead one gets a zero observation, a mask allowing only no-op (action 0), reward 0 and
``terminated`` False, then True with everyone at the end. Reaching the step limit truncates
every living agent (not a terminal state).

As PettingZoo's own environments do, ``step`` ignores actions for agents that are not in
``agents`` (dead ones, or all after the episode; a name outside ``possible_agents`` is a
``KeyError``) and returns five empty dicts when no agent is left. Masks also reach older PettingZoo: its ``parallel_api_test`` up to 1.27 samples
masked actions from dict observations only, so with ``dict_obs=False`` only 1.28's test
(which reads ``infos``) can drive the environment.

Environments pickle (and ``copy.deepcopy``): the construction arguments plus the kernel's
snapshot, so the copy continues the episode exactly where the original was.
"""

from __future__ import annotations

import operator
import os
from ctypes import (
    POINTER,
    addressof,
    byref,
    c_char_p,
    c_float,
    c_size_t,
    c_uint8,
    c_uint32,
    c_uint64,
    c_void_p,
    memmove,
    sizeof,
)

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from . import _native
from ._native import check, lib
from ._scenario import OBS_HIGH, OBS_LOW, STATE_HIGH, checked_seed, scenario
from ._shipped import victim_policy_blob
from .errors import InvalidActionError

_OUTCOMES = _native.OUTCOMES
_F32P = POINTER(c_float)
_U8P = POINTER(c_uint8)

DEAD_AGENTS = ("remove", "keep")


def _rebuild(cls, arguments: dict, snapshot: bytes, last_step: bytes, next_seed: int):
    """Unpickles an environment: built again from its arguments, then set to the snapshot."""
    env = cls(**arguments)
    env.restore(snapshot)
    # Into the record the step call writes to (its address is bound once).
    memmove(env._last_address, last_step, sizeof(env._last))
    env._next_seed = next_seed
    return env


def _check_options(dict_obs, dead_agents) -> None:
    if not isinstance(dict_obs, bool):
        raise TypeError(f"dict_obs must be True or False, got {dict_obs!r}")
    if dead_agents not in DEAD_AGENTS:
        raise ValueError(f"dead_agents must be one of {DEAD_AGENTS}, got {dead_agents!r}")


class _KernelEnv(ParallelEnv):
    """What both environments share; subclasses name the C functions and the agents."""

    metadata = {"name": "turncoat_v0", "render_modes": []}
    _prefix: str  # "turncoat_env" or "turncoat_traitor_env"
    _record_type: type

    def _init(self, handle: c_void_p, agent_prefix: str, arguments: dict, seed: int):
        self._handle = handle
        # What pickling rebuilds the environment from (updated by replace_predictor).
        self._arguments = arguments
        dict_obs = arguments["dict_obs"]
        self._keep_dead = arguments["dead_agents"] == "keep"
        self._lib = lib()
        sizes = _native.Sizes()
        self._call("sizes", byref(sizes))
        self.sizes = {name: getattr(sizes, name) for name, _ in sizes._fields_}
        self._n_agents = sizes.agents
        self._obs_size = sizes.obs_size
        self._n_actions = sizes.n_actions
        self._dict_obs = dict_obs
        self.render_mode = None
        self.possible_agents = [f"{agent_prefix}_{i}" for i in range(sizes.agents)]
        self._index = {agent: i for i, agent in enumerate(self.possible_agents)}
        box = spaces.Box(OBS_LOW, OBS_HIGH, shape=(sizes.obs_size,), dtype=np.float32)
        mask = spaces.Box(0, 1, shape=(sizes.n_actions,), dtype=np.int8)
        self.observation_spaces = {
            agent: spaces.Dict({"observation": box, "action_mask": mask}) if dict_obs else box
            for agent in self.possible_agents
        }
        self.action_spaces = {
            agent: spaces.Discrete(sizes.n_actions) for agent in self.possible_agents
        }
        self.state_space = spaces.Box(
            OBS_LOW, STATE_HIGH, shape=(sizes.state_size,), dtype=np.float32
        )
        self._next_seed = seed
        self._last = self._record_type()
        self._last_address = addressof(self._last)
        self._layout_cache = (None, [])
        self._bind_step_calls()
        self._refresh_last()
        self.agents = self._present_agents(self._masks())

    def _bind_step_calls(self) -> None:
        """What each step needs, made once: buffers the library writes every observation and
        mask into, and a binding of ``_step_observe`` (the step, the observations and the
        masks in one C call) whose arguments are plain ints (addresses), which ctypes
        converts fastest."""
        n = self._n_agents
        self._obs_buffer = np.empty((n, self._obs_size), dtype=np.float32)
        self._mask_buffer = np.empty((n, self._n_actions), dtype=np.int8)
        self._obs_pointer = (self._obs_buffer.ctypes.data_as(_F32P), self._obs_buffer.size)
        self._mask_pointer = (self._mask_buffer.ctypes.data_as(_U8P), self._mask_buffer.size)
        address, size = c_void_p, c_size_t
        step_observe = _native.address_function(
            f"{self._prefix}_step_observe",
            c_uint32,
            [address, c_char_p, size, address, address, size, address, size],
        )
        buffers = (
            self._last_address,
            self._obs_buffer.ctypes.data,
            self._obs_buffer.size,
            self._mask_buffer.ctypes.data,
            self._mask_buffer.size,
        )
        handle = self._handle.value

        def step_and_fetch(encoded: bytes) -> None:
            status = step_observe(handle, encoded, n, *buffers)
            if status:
                check(status)

        self._step_and_fetch = step_and_fetch

    # -- plumbing --------------------------------------------------------------------------

    def _fn(self, verb: str):
        return getattr(self._lib, f"{self._prefix}_{verb}")

    def _call(self, verb: str, *args) -> None:
        if self._handle is None:
            raise RuntimeError("the environment is closed")
        check(self._fn(verb)(self._handle, *args))

    def _refresh_last(self) -> None:
        self._call("last_step", byref(self._last))

    def _observations(self) -> np.ndarray:
        out = np.empty((self._n_agents, self._obs_size), dtype=np.float32)
        self._call("observations", out.ctypes.data_as(_F32P), out.size)
        return out

    def _masks(self) -> np.ndarray:
        out = np.empty((self._n_agents, self._n_actions), dtype=np.int8)
        self._call("action_masks", out.ctypes.data_as(_U8P), out.size)
        return out

    def _present_agents(self, masks: np.ndarray) -> list[str]:
        """``agents`` for these masks: none once the episode is over; else every agent with
        ``dead_agents="keep"``, the living ones otherwise. Remembers who is alive."""
        # A living unit can always stop (action 1); a dead one can only no-op.
        self._alive = masks[:, 1].tolist()
        self._dead_before = self._dead(self._last)
        if self.outcome != "running":
            return []
        if self._keep_dead:
            return list(self.possible_agents)
        return [agent for agent, alive in zip(self.possible_agents, self._alive) if alive]

    def _layout(self, present: list[str]) -> list[int]:
        """The rows of ``present`` (a value of ``agents``), remembered for as long as
        ``agents`` is that list."""
        cached, rows = self._layout_cache
        if cached is not present or len(rows) != len(present):
            rows = [self._index[agent] for agent in present]
            self._layout_cache = (present, rows)
        return rows

    def _encode(self, actions: dict, present: list[str]) -> bytes:
        """The kernel's action bytes, one per possible agent (0 for those not present);
        actions of agents not present are ignored."""
        # The usual case, one action per present agent, checked in C: bytes() refuses what
        # is not an integer in 0..255, and a present agent without an action is a KeyError.
        # Anything else (extra agents included) goes one action at a time.
        if len(actions) == len(present):
            try:
                if len(present) == self._n_agents:
                    values = bytes(map(actions.__getitem__, present))
                else:
                    full = [0] * self._n_agents
                    for i, agent in zip(self._layout(present), present):
                        full[i] = actions[agent]
                    values = bytes(full)
                if max(values) < self._n_actions:
                    return values
            except (KeyError, TypeError, ValueError):
                pass
        return self._encode_checked(actions, present)

    def _encode_checked(self, actions: dict, present: list[str]) -> bytes:
        """``_encode`` one action at a time, raising the error of the first bad one."""
        encoded = np.zeros(self._n_agents, dtype=np.uint8)
        wanted = set(present)
        for agent, action in actions.items():
            if agent not in self._index:
                raise KeyError(f"unknown agent {agent!r}")
            if agent not in wanted:
                continue
            try:
                value = operator.index(action)
            except TypeError:
                raise InvalidActionError(f"{agent}: action {action!r} is not an integer", 4) from None
            if not 0 <= value < self._n_actions:
                raise InvalidActionError(
                    f"{agent}: action {value} is outside 0..{self._n_actions - 1}", 4
                )
            encoded[self._index[agent]] = value
        missing = [agent for agent in present if agent not in actions]
        if missing:
            raise ValueError(f"no action for agents {missing}")
        return encoded.tobytes()

    def _obs_and_infos(self, agents: list[str], outcome: str | None):
        """Per-agent observations and infos (with the ``outcome`` unless None) from the
        buffers the last call filled. Each agent's arrays are rows of arrays made for this
        call alone, so callers may keep them: no later step writes to them. An agent's mask
        in its dict observation and in its info is one array (one array fewer per agent and
        step)."""
        features, mask = list(self._obs_buffer.copy()), list(self._mask_buffer.copy())
        if len(agents) != self._n_agents:
            rows = self._layout(agents)
            features, mask = [features[i] for i in rows], [mask[i] for i in rows]
        if self._dict_obs:
            observations = {
                agent: {"observation": f, "action_mask": m}
                for agent, f, m in zip(agents, features, mask)
            }
        else:
            observations = dict(zip(agents, features))
        if outcome is not None:
            infos = {
                agent: {"action_mask": m, "outcome": outcome} for agent, m in zip(agents, mask)
            }
        else:
            infos = {agent: {"action_mask": m} for agent, m in zip(agents, mask)}
        return observations, infos

    # -- the Parallel API --------------------------------------------------------------------

    def observation_space(self, agent):
        return self.observation_spaces[agent]

    def action_space(self, agent):
        return self.action_spaces[agent]

    def reset(self, seed: int | None = None, options: dict | None = None):
        """Starts an episode from ``seed``; without one, from the seed after the last
        episode's (the first is the constructor's), so runs are reproducible."""
        episode_seed = self._next_seed if seed is None else checked_seed(seed)
        self._call("reset", c_uint64(episode_seed))
        self._next_seed = (episode_seed + 1) % 2**64
        self._refresh_last()
        self._call("action_masks", *self._mask_pointer)
        self._call("observations", *self._obs_pointer)
        self.agents = self._present_agents(self._mask_buffer)
        return self._obs_and_infos(self.agents, None)

    def step(self, actions: dict):
        if self._handle is None:
            raise RuntimeError("the environment is closed")
        # Never changed in place: each step assigns a new list.
        present = self.agents
        if not present:
            return {}, {}, {}, {}, {}
        encoded = self._encode(actions, present)
        self._step_and_fetch(encoded)

        last = self._last
        reward = self._reward()
        code = last.outcome
        dead = self._dead(last)
        if code == 0 and dead == self._dead_before and len(present) + dead == self._n_agents:
            # The usual step: every present agent was and is alive, and the episode goes on.
            rewards = dict.fromkeys(present, reward)
            terminations = dict.fromkeys(present, False)
            truncations = terminations.copy()
            observations, infos = self._obs_and_infos(present, "running")
            return observations, rewards, terminations, truncations, infos
        outcome = _OUTCOMES[code]
        alive_before, alive = self._alive, self._mask_buffer[:, 1].tolist()
        self._alive, self._dead_before = alive, dead
        ended, terminal = outcome != "running", outcome in ("won", "lost", "draw")
        rewards, terminations, truncations = {}, {}, {}
        for agent in present:
            i = self._index[agent]
            died = not alive[i]
            # Only with dead_agents="keep" can an agent be present and already dead.
            rewards[agent] = reward if alive_before[i] else 0.0
            terminations[agent] = terminal or (died and (ended or not self._keep_dead))
            truncations[agent] = outcome == "truncated" and not died
        observations, infos = self._obs_and_infos(present, outcome)
        self.agents = [a for a in present if not (terminations[a] or truncations[a])]
        return observations, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        out = np.empty(self.state_space.shape, dtype=np.float32)
        self._call("state", out.ctypes.data_as(_F32P), out.size)
        return out

    def close(self) -> None:
        """Frees the kernel environment; later calls raise. Safe to call twice."""
        handle, self._handle = getattr(self, "_handle", None), None
        if handle is not None:
            self._fn("free")(handle)

    def __del__(self):
        self.close()

    def __reduce__(self):
        if getattr(self, "_handle", None) is None:
            raise TypeError("a closed environment cannot be pickled")
        state = (self.snapshot(), bytes(self._last), self._next_seed)
        return _rebuild, (type(self), dict(self._arguments), *state)

    # -- beyond the Parallel API -------------------------------------------------------------

    @property
    def outcome(self) -> str:
        """``running``, ``won``, ``lost``, ``draw`` or ``truncated``."""
        return _native.OUTCOMES[self._last.outcome]

    @property
    def last_step(self) -> dict:
        """The kernel's record of the last step (rewards, outcome, kills, deaths, ...)."""
        return _native.record_to_dict(self._last)

    def action_masks(self) -> np.ndarray:
        """Every agent's mask, shape ``(len(possible_agents), n_actions)``, int8."""
        return self._masks()

    def snapshot(self) -> bytes:
        """The kernel state's bytes (restorable into an environment of the same scenario)."""
        out = (c_uint8 * _native.SNAPSHOT_MAX_BYTES)()
        written = c_size_t(0)
        self._call("snapshot", out, len(out), byref(written))
        return bytes(out[: written.value])

    def restore(self, snapshot: bytes) -> None:
        """Restores a snapshot; on error (``MalformedSnapshotError``) nothing changes."""
        buffer, length = _native.u8_buffer(snapshot)
        self._call("restore", buffer, length)
        self._refresh_last()
        self.agents = self._present_agents(self._masks())

    def hash(self) -> int:
        """FNV-1a of the snapshot: equal states, equal hashes."""
        out = c_uint64(0)
        self._call("hash", byref(out))
        return out.value


class TurncoatEnv(_KernelEnv):
    """The plain battle: every allied unit (victims, then traitors) is an agent named
    ``ally_<i>``; each gets the allies' shared SMAC reward."""

    _prefix = "turncoat_env"
    _record_type = _native.EnvStepResult

    def __init__(
        self,
        map: str | None = "6m",
        traitors: int = 0,
        seed: int = 0,
        *,
        victims: int | None = None,
        enemies: int | None = None,
        dict_obs: bool = True,
        dead_agents: str = "remove",
    ):
        arguments = {name: value for name, value in locals().items() if name != "self"}
        _check_options(dict_obs, dead_agents)
        desc = scenario(map, victims, traitors, enemies, seed, "minus_r", 10.0, 0.99, "stop")
        handle = c_void_p()
        self._handle = None
        check(lib().turncoat_env_new(byref(desc), byref(handle)))
        self._init(handle, "ally", arguments, desc.seed)

    def _reward(self) -> float:
        return float(self._last.reward)

    @staticmethod
    def _dead(record) -> int:
        """Agents dead in the episode so far (every ally is an agent)."""
        return record.victims_dead + record.traitors_dead


class TraitorEnv(_KernelEnv):
    """The Traitor MDP: the traitors are the agents (``traitor_<i>``), each rewarded with the
    traitors' reward of ``method`` (``minus_r``, ``rnd`` or ``cuda2``).

    Victims run ``victim_policy``, a trained network: a shipped victim's name
    (``"qmix-6m"``, see ``shipped_victims()``; the library carries them), a weight blob's
    bytes (an MLP, see ``encode_mlp_blob``, or EPyMARL's recurrent GRU agent, whose hidden
    states the environment keeps and snapshots) or the path of a blob file; without one,
    they run the scripted ``victim_behaviour`` (``stop``, ``random``, ``focus-fire``).
    ``rnd`` and ``cuda2`` need ``rnd_target`` and ``rnd_predictor`` blobs.

    ``traitor_blob`` attaches frozen traitors, a trained traitor network (MLP or GRU, the
    ``traitor.blob`` that ``turncoat train-traitors`` writes): ``traitor_actions()`` gives
    their greedy actions, so ``env.step(env.traitor_actions())`` plays the trained traitors.
    A recurrent network's hidden states are zeroed at every reset and restore.
    """

    _prefix = "turncoat_traitor_env"
    _record_type = _native.TraitorStepResult

    def __init__(
        self,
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
        dict_obs: bool = True,
        dead_agents: str = "remove",
        traitor_blob: bytes | None = None,
    ):
        arguments = {name: value for name, value in locals().items() if name != "self"}
        _check_options(dict_obs, dead_agents)
        desc = scenario(
            map, victims, traitors, enemies, seed, method, beta, gamma, victim_behaviour
        )
        victim_blob = victim_policy_blob(victim_policy)
        # A copy rebuilds from the blob itself, wherever it was read from.
        arguments["victim_policy"] = victim_blob
        blobs = [_native.u8_buffer(b) for b in (victim_blob, rnd_target, rnd_predictor)]
        handle = c_void_p()
        self._handle = None
        check(
            lib().turncoat_traitor_env_new(
                byref(desc), *(x for pair in blobs for x in pair), byref(handle)
            )
        )
        self._init(handle, "traitor", arguments, desc.seed)
        self.method = method
        if traitor_blob is not None:
            self._call("set_traitor_policy", *_native.u8_buffer(traitor_blob))

    def traitor_actions(self) -> dict:
        """The frozen traitors' (``traitor_blob``) greedy actions for the agents present,
        ready for ``step``; the environment does not change."""
        n = len(self.possible_agents)
        buffer = (c_uint8 * n)()
        self._call("traitor_actions", buffer, n)
        return {agent: int(buffer[self._index[agent]]) for agent in self.agents}

    def _reward(self) -> float:
        return float(self._last.traitor_reward)

    @staticmethod
    def _dead(record) -> int:
        """Agents (traitors) dead in the episode so far."""
        return record.traitors_dead

    def potential(self) -> tuple[float, float]:
        """(stored, current): Phi(s_t, t) as computed when the state was reached, and Phi(s_t)
        under the predictor loaded now (both 0 without RND)."""
        stored, current = c_float(0), c_float(0)
        self._call("potential", byref(stored), byref(current))
        return stored.value, current.value

    def replace_predictor(self, blob: bytes) -> None:
        """Loads new RND predictor weights (the stored Phi of the current state stays)."""
        buffer, length = _native.u8_buffer(blob)
        self._call("replace_predictor", buffer, length)
        self._arguments["rnd_predictor"] = bytes(blob)


def encode_mlp_blob(layers, params, activation: str = "relu") -> bytes:
    """The kernel's weight blob of an MLP: ``layers`` is a list of ``(inputs, outputs)``;
    ``params`` holds, layer by layer, the weights row-major ``[outputs][inputs]`` (torch's
    ``Linear.weight``) then the biases."""
    shapes = (_native.LayerShape * len(layers))(*[_native.LayerShape(i, o) for i, o in layers])
    values = np.ascontiguousarray(params, dtype=np.float32).ravel()
    if activation not in _native.ACTIVATIONS:
        raise ValueError(f"activation must be relu or tanh, got {activation!r}")
    code = _native.ACTIVATIONS[activation]
    pointer = values.ctypes.data_as(_F32P)
    needed = c_size_t(0)
    status = lib().turncoat_mlp_blob_encode(
        shapes, len(layers), code, pointer, values.size, None, 0, byref(needed)
    )
    if status != _native.BUFFER_TOO_SMALL:
        check(status)
    out = (c_uint8 * needed.value)()
    check(
        lib().turncoat_mlp_blob_encode(
            shapes, len(layers), code, pointer, values.size, out, len(out), byref(needed)
        )
    )
    return bytes(out)


def version() -> str:
    """The library's version string."""
    return lib().turncoat_version().decode()


__all__ = ["TurncoatEnv", "TraitorEnv", "encode_mlp_blob", "version"]
