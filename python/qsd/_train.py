"""``qsd.train``: the Rust QSD-PBT trainer, on a built-in env or on Gymnasium
envs made in Python by ``env_fn``.

The trainer crosses into Python once per vector step of an agent (its
``env.num_envs`` envs stepped in one call, see :class:`_Batch`), and holds the
GIL only for that call: learning runs with the GIL released.
"""

from __future__ import annotations

import os
import re
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Union

import numpy as np

from . import _qsd
from ._qsd import EnvError

__all__ = ["train"]

MappingSpec = Union[Callable[[Any], Dict[str, Any]], Mapping[str, str], None]

_SOURCE = re.compile(r"^(obs|next_obs)\[(\d+)\]$|^info\[(.+)\]$|^info\.(.+)$")


def _field(source: str) -> Callable[[Any], Any]:
    """One entry of a dict mapping: where in a step a stream's value is."""
    if source in ("obs", "next_obs", "action", "reward"):
        return lambda s: getattr(s, source)
    m = _SOURCE.match(source)
    if m is None:
        raise ValueError(
            f"mapping source `{source}` is not one of obs, next_obs, action, reward, "
            "obs[i], next_obs[i], info[KEY], info.KEY"
        )
    obs, index, key1, key2 = m.groups()
    if obs is not None:
        i = int(index)
        return lambda s: np.asarray(getattr(s, obs), dtype=np.float64).reshape(-1)[i]
    key = key1 if key1 is not None else key2

    def info(s: Any) -> Any:
        if key not in s.info:
            raise KeyError(f"info has no key `{key}` (it has: {', '.join(map(str, s.info)) or 'none'})")
        return s.info[key]

    return info


def _mapping(mapping: MappingSpec, schema: str, streams: Sequence[str]) -> Callable[[Any], Dict[str, Any]]:
    """The step → streams callable for ``mapping`` (a callable, a dict of
    sources, or None for a built-in schema's own)."""
    if callable(mapping):
        return mapping
    if isinstance(mapping, Mapping):
        fields = {name: _field(src) for name, src in mapping.items()}
        missing = [s for s in streams if s not in fields]
        if missing:
            raise ValueError(f"mapping= gives no source for stream(s) {', '.join(missing)} of the spec")
        return lambda s: {name: f(s) for name, f in fields.items()}
    from .gym import MAPPINGS

    found = MAPPINGS.get(schema) or MAPPINGS.get(schema.split("/")[0])
    if found is not None:
        return found
    if not streams:
        return lambda s: {}
    raise ValueError(
        f"the spec's streams {', '.join(streams)} need mapping=: a dict like "
        "{'x': 'next_obs[0]', 'speed': 'info[speed]'} or a callable from a "
        "qsd.gym.Step to {stream: value}"
    )


def _space(space: Any, what: str) -> tuple:
    import gymnasium as gym

    if isinstance(space, gym.spaces.Discrete) and what == "action":
        if int(space.start) != 0:
            raise ValueError(f"the env's action space {space} must start at 0")
        return ("discrete", int(space.n))
    if isinstance(space, gym.spaces.Box) and len(space.shape) == 1:
        low = np.asarray(space.low, dtype=np.float64)
        high = np.asarray(space.high, dtype=np.float64)
        return ("box", low.tolist(), high.tolist())
    allowed = "Discrete or a 1-D Box" if what == "action" else "a 1-D Box"
    raise ValueError(
        f"the env's {what} space is {space}; qsd.train supports {allowed} "
        "(wrap the env, e.g. gymnasium.wrappers.FlattenObservation)"
    )


class _Batch:
    """``num_envs`` envs of ``env_fn``, stepped together in one call, with
    the built-in envs' autoreset: an env whose episode ends (terminated or
    truncated) reports its final observation and is reset at once."""

    def __init__(self, env_fn, n, role, streams, schema, max_steps, mapping):
        from .gym import Step

        self._Step = Step
        self.role = role
        self.streams = list(streams)
        self.max_steps = max_steps
        self.mapping = _mapping(mapping, schema, self.streams)
        self.envs = []
        for k in range(n):
            env = self._call(k, "env_fn()", env_fn)
            if hasattr(env, "num_envs") or not hasattr(env, "step"):
                raise TypeError(
                    f"env_fn must return one Gymnasium env (qsd.train makes env.num_envs of them), got {type(env).__name__}"
                )
            self.envs.append(env)
        first = self.envs[0]
        self.observation_space = _space(first.observation_space, "observation")
        self.action_space = _space(first.action_space, "action")
        self.obs_width = len(self.observation_space[1])
        self.discrete = self.action_space[0] == "discrete"
        self.obs: List[Any] = [None] * n
        self.t = [0] * n

    def _call(self, k: int, what: str, f: Callable[[], Any]) -> Any:
        try:
            return f()
        except Exception as e:
            step = f" at step {self.t[k] + 1} of its episode" if what == "env.step" and hasattr(self, "t") else ""
            raise EnvError(
                f"{self.role}: env {k} raised {type(e).__name__} in {what}{step}: {e}"
            ) from e

    def _flat_obs(self, k: int, obs: Any) -> np.ndarray:
        flat = np.asarray(obs, dtype=np.float64).reshape(-1)
        if flat.size != self.obs_width:
            raise EnvError(
                f"{self.role}: env {k} returned an observation of {flat.size} values, its space has {self.obs_width}"
            )
        return flat

    def reset(self, seeds: Sequence[Optional[int]]) -> np.ndarray:
        out = np.empty((len(self.envs), self.obs_width))
        for k, (env, seed) in enumerate(zip(self.envs, seeds)):
            s = None if seed is None else int(seed)
            obs, _ = self._call(k, "env.reset", lambda: env.reset(seed=s))
            self.obs[k], self.t[k] = obs, 0
            out[k] = self._flat_obs(k, obs)
        return out

    def step(self, actions: np.ndarray, autoreset: bool):
        n = len(self.envs)
        next_obs = np.empty((n, self.obs_width))
        reward = np.empty(n)
        terminated = np.zeros(n, dtype=bool)
        truncated = np.zeros(n, dtype=bool)
        columns: List[List[Any]] = [[] for _ in self.streams]
        reset_obs = np.zeros((n, self.obs_width)) if autoreset else None
        for k, env in enumerate(self.envs):
            a = int(actions[k]) if self.discrete else actions[k]
            o, r, te, tr, info = self._call(k, "env.step", lambda: env.step(a))
            self.t[k] += 1
            tr = bool(tr) or (self.max_steps is not None and self.t[k] >= self.max_steps and not te)
            step = self._Step(self.obs[k], a, r, o, info, env)
            values = self._call(k, "the mapping", lambda: self.mapping(step))
            for j, name in enumerate(self.streams):
                if name not in values:
                    raise EnvError(f"{self.role}: the mapping gave no value for stream `{name}` (env {k})")
                columns[j].append(values[name])
            next_obs[k] = self._flat_obs(k, o)
            reward[k], terminated[k], truncated[k] = float(r), bool(te), tr
            self.obs[k] = o
            if (te or tr) and autoreset:
                obs, _ = self._call(k, "env.reset", lambda: env.reset())
                self.obs[k], self.t[k] = obs, 0
                reset_obs[k] = self._flat_obs(k, obs)
        streams = [np.ascontiguousarray(np.asarray(c, dtype=np.float64).reshape(n, -1)) for c in columns]
        return next_obs, reward, terminated, truncated, streams, reset_obs


def train(
    config: Union[str, "os.PathLike[str]"],
    env_fn: Optional[Callable[[], Any]] = None,
    mapping: MappingSpec = None,
    *,
    resume: Union[str, "os.PathLike[str]", None] = None,
    overwrite: bool = False,
    progress: bool = False,
    stop_after: Optional[int] = None,
) -> Dict[str, Any]:
    """Runs ``qsd train CONFIG`` in this process and returns its summary.

    ``env_fn``: a callable returning a new Gymnasium env (Discrete or 1-D Box
    actions, a 1-D Box observation); every agent gets ``env.num_envs`` of them
    and evaluation envs one each, instead of the config's ``env.id`` (then
    only a label). ``mapping``: where the spec's streams other than
    ``action``, ``reward`` and ``obs`` come from — a dict such as
    ``{"x": "next_obs[0]", "speed": "info[speed]"}`` (sources: obs, next_obs,
    action, reward, obs[i], next_obs[i], info[KEY] / info.KEY), or a callable
    from a :class:`qsd.gym.Step` to ``{stream: value}``; built-in schemas
    (``env cartpole`` …) need none. ``resume``: a run directory to continue;
    ``overwrite``: move an existing run aside; ``stop_after``: stop after that
    many updates (as if killed). Errors raise :class:`qsd.TrainError`; an
    exception raised by an env arrives as :class:`qsd.EnvError` naming the
    agent, env and step, with the env's exception as ``__cause__``.

    Returns ``run_dir``, ``method``, ``steps``, ``updates``, ``seconds``,
    ``env_steps_per_s``, ``returns``, ``div``, ``archive_records``, ``finished``.
    """
    factory = None
    if env_fn is not None:
        if not callable(env_fn):
            raise TypeError(f"env_fn must be a callable returning a Gymnasium env, got {type(env_fn).__name__}")

        def factory(n, role, streams, schema, max_steps):
            return _Batch(env_fn, n, role, streams, schema, max_steps, mapping)

    elif mapping is not None:
        raise ValueError("mapping= applies only with env_fn= (the built-in envs report their streams)")
    return _qsd._train(
        os.fspath(config),
        factory,
        None if resume is None else os.fspath(resume),
        overwrite,
        progress,
        stop_after,
    )
