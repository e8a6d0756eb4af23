"""Gymnasium wrappers that compute a `.bd` spec's BDs while an env runs.

``BDWrapper(env, spec)`` maps every step to the spec's streams, folds it into
the streaming encoder, and when the episode ends puts its BD vector into
``info["bd"]`` (equal, bit for bit, to ``spec.evaluate`` on the recorded
streams). ``BDVectorWrapper`` does the same for a Gymnasium vector env with one
encoder call per vector step: ``info["bd"]`` is num_envs x L with NaN rows
for envs whose episode did not end, and ``info["_bd"]`` the mask of those that did.

A *mapping* turns a step into stream values. Built-in schemas have one
(``MAPPINGS``); for a spec with its own ``streams { }`` pass ``mapping=``, a
callable taking a :class:`Step` and returning ``{stream name: value}``. In the
vector wrapper every field of the step is batched over envs (leading axis).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Dict, Mapping, Optional, Union

import gymnasium as gym
import numpy as np

from . import Spec, check

__all__ = ["Step", "MAPPINGS", "BDWrapper", "BDVectorWrapper"]


@dataclass
class Step:
    """One env step, as a mapping sees it."""

    obs: Any
    """The observation the action was chosen in."""
    action: Any
    reward: Any
    next_obs: Any
    """The observation after the step (the final one when the episode ended)."""
    info: Mapping[str, Any]
    env: Any
    """The wrapped env (e.g. to read an ALE env's RAM)."""


StreamMapping = Callable[[Step], Dict[str, Any]]


def _cartpole(s: Step) -> Dict[str, Any]:
    # The schema's x and theta are the state after the step (obs entries 0 and 2).
    nxt = np.asarray(s.next_obs, dtype=np.float64)
    return {
        "action": s.action,
        "reward": s.reward,
        "obs": s.obs,
        "x": nxt[..., 0],
        "theta": nxt[..., 2],
    }


def _mujoco(s: Step) -> Dict[str, Any]:
    # Gymnasium v5 locomotion envs report both in info.
    return {
        "action": s.action,
        "reward": s.reward,
        "obs": s.obs,
        "x_position": s.info["x_position"],
        "x_velocity": s.info["x_velocity"],
    }


def _atari(s: Step) -> Dict[str, Any]:
    # ale-py: info["lives"]; the RAM after the step from the emulator. The
    # action must index ALE's full action set (make the env with
    # full_action_space=True), as the schema's ids are ALE ids.
    ale = s.env.unwrapped.ale
    return {
        "action": s.action,
        "reward": s.reward,
        "lives": s.info["lives"],
        "ram": np.asarray(ale.getRAM(), dtype=np.float64),
    }


MAPPINGS: Dict[str, StreamMapping] = {
    "cartpole": _cartpole,
    "mujoco/hopper": _mujoco,
    "mujoco/walker2d": _mujoco,
    "mujoco/humanoid": _mujoco,
    "atari": _atari,
}
"""The built-in schemas' mappings from Gymnasium steps to streams."""


def _resolve(spec: Union[Spec, str, Any], mapping: Optional[StreamMapping]):
    if not isinstance(spec, Spec):
        spec = check(spec)
    if mapping is None:
        mapping = MAPPINGS.get(spec.schema)
        if mapping is None:
            raise ValueError(
                f"schema `{spec.schema}` has no built-in mapping (built-in: "
                f"{', '.join(MAPPINGS)}); pass mapping=, a callable from a "
                "qsd.gym.Step to {stream name: value}"
            )
    return spec, mapping


def _horizon(env: Any, horizon: Optional[int]) -> int:
    if horizon is not None:
        return horizon
    max_steps = getattr(getattr(env, "spec", None), "max_episode_steps", None)
    return int(max_steps) if max_steps else 1000


def _feature_space(space: gym.Space, num_features: int) -> gym.spaces.Box:
    if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
        raise ValueError(
            "features_in_obs=True needs a flat Box observation space, got " f"{space}"
        )
    low = np.concatenate([space.low.astype(np.float32), np.full(num_features, -np.inf, np.float32)])
    high = np.concatenate([space.high.astype(np.float32), np.full(num_features, np.inf, np.float32)])
    return gym.spaces.Box(low, high, dtype=np.float32)


class BDWrapper(gym.Wrapper):
    """Puts the episode's BD vector into ``info["bd"]`` when it ends.

    ``features_in_obs=True`` appends the encoder's features (the state of the
    spec's accumulators, normalized) to the observation, as the trainer's BD
    estimators see them; the observation space must be a flat Box.
    """

    def __init__(
        self,
        env: gym.Env,
        spec: Union[Spec, str, Any],
        mapping: Optional[StreamMapping] = None,
        features_in_obs: bool = False,
        horizon: Optional[int] = None,
    ):
        super().__init__(env)
        self.bd_spec, self.mapping = _resolve(spec, mapping)
        self.encoder = self.bd_spec.encoder(1, _horizon(env, horizon))
        self.features_in_obs = features_in_obs
        self._used = self.bd_spec.used_streams
        self._obs: Any = None
        if features_in_obs:
            self.observation_space = _feature_space(env.observation_space, self.encoder.num_features)

    def _observe(self, obs: Any) -> Any:
        if not self.features_in_obs:
            return obs
        return np.concatenate([np.asarray(obs, np.float32).ravel(), self.encoder.features()[0]])

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.encoder.reset()
        self._obs = obs
        return self._observe(obs), info

    def step(self, action):
        next_obs, reward, terminated, truncated, info = self.env.step(action)
        values = self.mapping(Step(self._obs, action, reward, next_obs, info, self.env))
        self.encoder.update({k: np.asarray(values[k])[None] for k in self._used})
        self._obs = next_obs
        if terminated or truncated:
            info = dict(info)
            info["bd"] = self.encoder.finalize(0)
        return self._observe(next_obs), reward, terminated, truncated, info


class BDVectorWrapper(gym.vector.VectorWrapper):
    """``BDWrapper`` for a Gymnasium vector env: one encoder call per vector step.

    Supports the NEXT_STEP (Gymnasium's default) and SAME_STEP autoreset modes.
    """

    def __init__(
        self,
        env: gym.vector.VectorEnv,
        spec: Union[Spec, str, Any],
        mapping: Optional[StreamMapping] = None,
        features_in_obs: bool = False,
        horizon: Optional[int] = None,
    ):
        super().__init__(env)
        self.bd_spec, self.mapping = _resolve(spec, mapping)
        n = env.num_envs
        self.encoder = self.bd_spec.encoder(n, _horizon(env, horizon))
        self.features_in_obs = features_in_obs
        self._used = self.bd_spec.used_streams
        self._width = len(self.bd_spec.columns)
        mode = env.metadata.get("autoreset_mode", gym.vector.AutoresetMode.NEXT_STEP)
        if mode not in (gym.vector.AutoresetMode.NEXT_STEP, gym.vector.AutoresetMode.SAME_STEP):
            raise ValueError(f"BDVectorWrapper supports NEXT_STEP and SAME_STEP autoreset, not {mode}")
        self._same_step = mode == gym.vector.AutoresetMode.SAME_STEP
        self._resetting = np.zeros(n, dtype=bool)
        self._obs: Any = None
        if features_in_obs:
            self.single_observation_space = _feature_space(
                env.single_observation_space, self.encoder.num_features
            )
            self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, n)

    def _observe(self, obs: Any) -> Any:
        if not self.features_in_obs:
            return obs
        flat = np.asarray(obs, np.float32).reshape(self.num_envs, -1)
        return np.concatenate([flat, self.encoder.features()], axis=1)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.encoder.reset()
        self._resetting[:] = False
        self._obs = obs
        return self._observe(obs), info

    def step(self, actions):
        next_obs, reward, terminated, truncated, info = self.env.step(actions)
        stepped = ~self._resetting  # NEXT_STEP: a resetting env took no step
        after = next_obs
        done = np.logical_or(terminated, truncated) & stepped
        if self._same_step and done.any():
            after = np.array(next_obs, copy=True)
            after[done] = np.stack([info["final_obs"][i] for i in np.flatnonzero(done)])
        values = self.mapping(Step(self._obs, actions, reward, after, info, self.env))
        self.encoder.update(
            {k: np.asarray(values[k]) for k in self._used}, mask=stepped
        )
        bd = np.full((self.num_envs, self._width), np.nan)
        for i in np.flatnonzero(done):
            bd[i] = self.encoder.finalize(i)
        if done.any():
            info = dict(info)
            info["bd"], info["_bd"] = bd, done
            self.encoder.reset(done)
        self._resetting = np.zeros(self.num_envs, dtype=bool) if self._same_step else done
        self._obs = next_obs
        return self._observe(next_obs), reward, terminated, truncated, info
