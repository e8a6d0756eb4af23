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

__all__ = ["train", "rollout", "cross_eval"]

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


def _is_vector(env: Any) -> bool:
    import gymnasium as gym

    return isinstance(env, gym.vector.VectorEnv)


def _single_env(env: Any, role: str) -> Any:
    """``env`` when it is one env; for a vector env, a new env of its first
    sub-env's kind (its ``env_fns[0]``, else ``gymnasium.make`` of its
    spec's id), for the probe and the evaluations, which play one env."""
    if not _is_vector(env):
        return env
    import gymnasium as gym

    fns = getattr(env, "env_fns", None)
    spec_id = getattr(getattr(env, "spec", None), "id", None)
    env.close()
    if fns:
        return fns[0]()
    if spec_id is not None:  # a vectorized implementation (make_vec's vector_entry_point)
        return gym.make(spec_id)
    raise TypeError(
        f"{role}: env_fn returned a {type(env).__name__} without env_fns or a registered id, so "
        "qsd.train cannot make the single env its probe and evaluations play; return a "
        "gymnasium.vector.SyncVectorEnv or AsyncVectorEnv, or one env"
    )


def _make_batch(env_fn, n, role, streams, schema, max_steps, mapping, single):
    """The envs behind one Rust ``EnvBatch``: ``n`` calls of ``env_fn`` for
    one env each, or one call returning a Gymnasium vector env of ``n`` envs
    (an agent's batch; ``single`` roles get one env of its kind)."""
    first = _Batch.call(role, 0, "env_fn()", env_fn)
    if _is_vector(first) and not single:
        return _VectorBatch(first, n, role, streams, schema, max_steps, mapping)
    first = _single_env(first, role)
    return _Batch(env_fn, n, role, streams, schema, max_steps, mapping, first)


class _Batch:
    """``num_envs`` envs of ``env_fn``, stepped together in one call, with
    the built-in envs' autoreset: an env whose episode ends (terminated or
    truncated) reports its final observation and is reset at once."""

    def __init__(self, env_fn, n, role, streams, schema, max_steps, mapping, first):
        from .gym import Step

        self._Step = Step
        self.role = role
        self.streams = list(streams)
        self.max_steps = max_steps
        self.mapping = _mapping(mapping, schema, self.streams)
        self.envs = [first]
        for k in range(1, n):
            self.envs.append(self._call(k, "env_fn()", env_fn))
        for env in self.envs:
            if _is_vector(env) or not hasattr(env, "step"):
                raise TypeError(
                    "env_fn must return one Gymnasium env (qsd.train makes env.num_envs of them) "
                    f"or a gymnasium.vector.VectorEnv of env.num_envs envs, got {type(env).__name__}"
                )
        self.observation_space = _space(first.observation_space, "observation")
        self.action_space = _space(first.action_space, "action")
        self.obs_width = len(self.observation_space[1])
        self.discrete = self.action_space[0] == "discrete"
        self.obs: List[Any] = [None] * n
        self.t = [0] * n

    @staticmethod
    def call(role: str, k: int, what: str, f: Callable[[], Any], step: str = "") -> Any:
        try:
            return f()
        except Exception as e:
            raise EnvError(f"{role}: env {k} raised {type(e).__name__} in {what}{step}: {e}") from e

    def _call(self, k: int, what: str, f: Callable[[], Any]) -> Any:
        step = f" at step {self.t[k] + 1} of its episode" if what == "env.step" and hasattr(self, "t") else ""
        return self.call(self.role, k, what, f, step)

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


def _info_at(infos: Mapping[str, Any], k: int) -> Dict[str, Any]:
    """Env ``k``'s entries of a vector env's batched ``info`` (a key counts
    where its ``_key`` mask is set; nested dicts likewise)."""
    out = {}
    for key, value in infos.items():
        if key.startswith("_"):
            continue
        mask = infos.get("_" + key)
        if mask is not None and not mask[k]:
            continue
        out[key] = _info_at(value, k) if isinstance(value, Mapping) else value[k]
    return out


class _VectorBatch:
    """An agent's envs as one Gymnasium vector env (``env_fn`` returned a
    ``gymnasium.vector.VectorEnv`` of ``env.num_envs`` envs), stepped with
    one ``step`` call per vector step and given the built-in envs'
    autoreset whatever the vector env's mode: a sub-env whose episode ends
    reports its final observation and info, and is reset at once. Under
    SAME_STEP the vector env has reset it (the final ones are in
    ``info["final_obs"]`` / ``info["final_info"]``); under NEXT_STEP and
    DISABLED, and for a truncation at the config's ``max_episode_steps``,
    the ended sub-envs are reset here by ``reset(options={"reset_mask": …})``,
    which also clears NEXT_STEP's pending reset (so no step is lost)."""

    def __init__(self, venv, n, role, streams, schema, max_steps, mapping):
        import gymnasium as gym

        from .gym import Step

        if venv.num_envs != n:
            raise ValueError(
                f"{role}: env_fn returned a vector env of {venv.num_envs} envs; the config's "
                f"env.num_envs is {n} (each agent's batch is one vector env of that many)"
            )
        mode = venv.metadata.get("autoreset_mode", gym.vector.AutoresetMode.NEXT_STEP)
        self.same_step = gym.vector.AutoresetMode(mode) == gym.vector.AutoresetMode.SAME_STEP
        self._Step = Step
        self.venv, self.n, self.role = venv, n, role
        self.streams = list(streams)
        self.max_steps = max_steps
        self.mapping = _mapping(mapping, schema, self.streams)
        self.subenvs = getattr(venv, "envs", None)
        self.observation_space = _space(venv.single_observation_space, "observation")
        self.action_space = _space(venv.single_action_space, "action")
        self.obs_width = len(self.observation_space[1])
        self.discrete = self.action_space[0] == "discrete"
        self.obs = np.zeros((n, self.obs_width))
        self.t = np.zeros(n, dtype=np.int64)

    def _call(self, what: str, f: Callable[[], Any]) -> Any:
        try:
            return f()
        except Exception as e:
            raise EnvError(f"{self.role}: the vector env raised {type(e).__name__} in {what}: {e}") from e

    def _flat(self, obs: Any, what: str) -> np.ndarray:
        flat = np.asarray(obs, dtype=np.float64).reshape(self.n, -1)
        if flat.shape[1] != self.obs_width:
            raise EnvError(
                f"{self.role}: the vector env's {what} has {flat.shape[1]} values per env, its space has {self.obs_width}"
            )
        return flat

    def reset(self, seeds: Sequence[Optional[int]]) -> np.ndarray:
        seed = [None if s is None else int(s) for s in seeds]
        obs, _ = self._call("reset", lambda: self.venv.reset(seed=seed))
        self.obs, self.t[:] = self._flat(obs, "reset observation"), 0
        return self.obs.copy()

    def step(self, actions: np.ndarray, autoreset: bool):
        a = actions.astype(np.int64) if self.discrete else actions
        o, r, te, tr, infos = self._call("step", lambda: self.venv.step(a))
        o = self._flat(o, "observation")
        te, tr = np.asarray(te, dtype=bool), np.asarray(tr, dtype=bool)
        self.t += 1
        reset_by_venv = (te | tr) & self.same_step
        if self.max_steps is not None:
            tr = tr | ((self.t >= self.max_steps) & ~te)
        ended = te | tr
        next_obs, columns = o.copy(), [[] for _ in self.streams]
        for k in range(self.n):
            info = _info_at(infos, k)
            if reset_by_venv[k]:
                final = np.asarray(infos["final_obs"][k], dtype=np.float64).reshape(-1)
                if final.size != self.obs_width:
                    raise EnvError(f"{self.role}: env {k}'s final observation has {final.size} values, its space has {self.obs_width}")
                next_obs[k] = final
                info = dict(info.get("final_info", {}))
            env = self.subenvs[k] if self.subenvs is not None else self.venv
            step = self._Step(self.obs[k], a[k].item() if self.discrete else a[k], float(r[k]), next_obs[k], info, env)
            values = _Batch.call(self.role, k, "the mapping", lambda: self.mapping(step))
            for j, name in enumerate(self.streams):
                if name not in values:
                    raise EnvError(f"{self.role}: the mapping gave no value for stream `{name}` (env {k})")
                columns[j].append(values[name])
        after = o.copy()
        to_reset = ended & ~reset_by_venv
        if to_reset.any():
            mask = to_reset.copy()
            fresh, _ = self._call("reset", lambda: self.venv.reset(options={"reset_mask": mask}))
            after[to_reset] = self._flat(fresh, "reset observation")[to_reset]
        self.t[ended] = 0
        self.obs = after
        streams = [np.ascontiguousarray(np.asarray(c, dtype=np.float64).reshape(self.n, -1)) for c in columns]
        return next_obs, np.asarray(r, dtype=np.float64), te, tr, streams, after.copy()


def _factory(env_fn: Optional[Callable[[], Any]], mapping: MappingSpec):
    """What the Rust side calls to make envs from ``env_fn`` (None: the
    registry's)."""
    if env_fn is None:
        if mapping is not None:
            raise ValueError("mapping= applies only with env_fn= (the built-in envs report their streams)")
        return None
    if not callable(env_fn):
        raise TypeError(f"env_fn must be a callable returning a Gymnasium env, got {type(env_fn).__name__}")

    def factory(n, role, streams, schema, max_steps, single):
        return _make_batch(env_fn, n, role, streams, schema, max_steps, mapping, single)

    return factory


def _checkpoint(run: Union[str, "os.PathLike[str]"], agent: int, step: Optional[int]) -> str:
    """The archived checkpoint of ``agent`` at ``step`` (None: its last) in
    the run directory ``run``'s ``archive.jsonl``."""
    import json

    path = os.path.join(os.fspath(run), "archive.jsonl")
    with open(path, encoding="utf-8") as f:
        lines = [json.loads(line) for line in f if line.strip()]
    records = [r for r in lines[1:] if r.get("agent") == agent and r.get("checkpoint")]
    if not records:
        agents = sorted({r.get("agent") for r in lines[1:]})
        raise ValueError(f"{path}: no archived checkpoint of agent {agent} (agents: {agents})")
    if step is None:
        chosen = records[-1]
    else:
        found = [r for r in records if r.get("step") == step]
        if not found:
            steps = [r["step"] for r in records]
            raise ValueError(f"{path}: agent {agent} has no checkpoint at step {step} (its steps: {steps})")
        chosen = found[-1]
    return os.path.join(os.fspath(run), chosen["checkpoint"])


def rollout(
    run: Union[str, "os.PathLike[str]"],
    agent: int,
    step: Optional[int] = None,
    env_fn: Optional[Callable[[], Any]] = None,
    mapping: MappingSpec = None,
    *,
    episodes: int = 1,
    seed: int = 0,
    greedy: bool = False,
    out: Union[str, "os.PathLike[str]", None] = None,
) -> Dict[str, Any]:
    """Plays an archived policy of the run directory ``run``: agent
    ``agent``'s checkpoint at ``step`` (None: its last), ``episodes``
    episodes from ``reset(seed=seed)`` (later episodes continue the env's
    RNG), sampling its actions (``greedy``: the most likely / mean action).

    ``env_fn`` / ``mapping`` as for :func:`train` (a run of
    ``qsd.train(env_fn=…)`` needs them); without, the run's registry env,
    and the episodes are those of ``qsd rollout --policy CKPT --episodes K
    --seed S``. ``out``: also write the trajectory as NPZ (``qsd eval``'s
    input).

    Returns ``checkpoint``, ``returns`` and ``episode_lengths`` (per
    episode), ``steps``, ``bd_names`` and ``bd`` (per episode, the run's
    spec by the exact evaluator), ``out``.
    """
    checkpoint = _checkpoint(run, agent, step)
    return _qsd._rollout(
        checkpoint,
        _factory(env_fn, mapping),
        episodes,
        seed,
        greedy,
        None if out is None else os.fspath(out),
    )


def cross_eval(
    run: Union[str, "os.PathLike[str]"],
    spec: Union[str, "os.PathLike[str]"],
    out: Union[str, "os.PathLike[str]"],
    env_fn: Optional[Callable[[], Any]] = None,
    mapping: MappingSpec = None,
    *,
    episodes: Optional[int] = None,
    seed: int = 0,
    greedy: bool = False,
) -> str:
    """``qsd cross-eval RUN --spec SPEC --out OUT``: every archived
    checkpoint of ``run`` played again and evaluated under ``spec``, into the
    new run directory ``out`` (``qsd.score`` reads it). ``env_fn`` /
    ``mapping`` as for :func:`train`, the mapping giving ``spec``'s streams;
    without, the run's registry env. Returns the command's summary line."""
    return _qsd._cross_eval(
        os.fspath(run),
        os.fspath(spec),
        os.fspath(out),
        _factory(env_fn, mapping),
        episodes,
        seed,
        greedy,
    )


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
    return _qsd._train(
        os.fspath(config),
        _factory(env_fn, mapping),
        None if resume is None else os.fspath(resume),
        overwrite,
        progress,
        stop_after,
    )
