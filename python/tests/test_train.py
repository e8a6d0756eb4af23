"""qsd.train on Gymnasium envs made in Python (env_fn=), then qsd.score on the run."""

import json
import textwrap
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import qsd
from conftest import ROOT, run_qsd

STEPS = 1024  # env steps per agent: 4 rounds of 4 envs x 64 steps


def config(tmp: Path, name: str, bd: Path, *, threads: int = 1, extra: str = "") -> Path:
    text = f"""
    env:
      id: cartpole
      num_envs: 4
    bd: {bd}
    diversity:
      measure: mean_pairwise
    method: qsd-pbt
    population: 2
    total_steps: {STEPS}
    seed: 3
    threads: {threads}
    out_dir: {tmp / "runs"}
    ppo:
      rollout_steps: 64
      minibatch_size: 64
      update_epochs: 1
    lambda:
      t0: 512
    archive:
      every: 512
      eval_episodes: 1
    """
    path = tmp / f"{name}.yaml"
    path.write_text(textwrap.dedent(text) + textwrap.dedent(extra))
    return path


def records(run_dir: Path):
    """The archive's evaluated checkpoints (after its header line of BD names)."""
    lines = [json.loads(line) for line in (run_dir / "archive.jsonl").read_text().splitlines()]
    assert "bd_names" in lines[0]
    return lines[1:]


def test_train_on_gymnasium_cartpole_then_score(tmp_path):
    cfg = config(tmp_path, "gym_cartpole", ROOT / "bd_specs" / "cartpole.bd")
    made = []

    def env_fn():
        made.append(1)
        return gym.make("CartPole-v1")

    s = qsd.train(cfg, env_fn=env_fn)
    assert s["finished"] and s["steps"] == STEPS and s["method"] == "qsd-pbt"
    # a probe, 2 agents x 4 training envs, 2 evaluation envs
    assert len(made) == 1 + 2 * 4 + 2
    run = Path(s["run_dir"])
    assert (run / "state").is_dir() and (run / "metrics.jsonl").exists()
    recs = records(run)
    assert recs and s["archive_records"] == len(recs)
    spec = qsd.check(ROOT / "bd_specs" / "cartpole.bd")
    for r in recs:
        bd = r["bd"]
        assert len(bd) == len(spec.bds)
        for b, info in zip(bd, spec.bds):
            lo, hi = info["range"]
            assert (lo is None or lo <= b) and (hi is None or b <= hi), (info["name"], b)
        assert r["quality"] >= 1  # CartPole pays 1 per step
    # the run directory scores as a CLI run's does
    div = run / "config.yaml"
    assert qsd.score(run / "archive.jsonl", div, samples=10) == run_qsd(
        "score", str(run / "archive.jsonl"), "--diversity", str(div), "--format", "json", "--samples", "10"
    )
    # and resumes from its checkpoint: a finished run has nothing left to train
    again = qsd.train(cfg, env_fn=env_fn, resume=run)
    assert again["steps"] == STEPS and again["updates"] == 0


INLINE = """
streams {
  action: discrete { LEFT, RIGHT }
  reward: number
  obs: vector(4)
  pole: number
  upright: bool
}
bd lean  = clamp(mean(pole), -0.21, 0.21) in [-0.21, 0.21]
bd still = count(upright) / len
"""


def inline_spec(tmp: Path) -> Path:
    path = tmp / "inline.bd"
    path.write_text(INLINE)
    return path


class Upright(gym.Wrapper):
    """Reports `upright` in info as a 0/1 int."""

    def step(self, a):
        o, r, te, tr, info = self.env.step(a)
        return o, r, te, tr, {**info, "upright": int(abs(o[2]) < 0.05)}


def test_own_streams_from_a_dict_mapping_are_deterministic_with_two_threads(tmp_path):
    bd = inline_spec(tmp_path)
    mapping = {"pole": "next_obs[2]", "upright": "info[upright]"}
    make = lambda: Upright(gym.make("CartPole-v1"))  # noqa: E731
    runs = []
    for name in ("a", "b"):
        cfg = config(tmp_path, name, bd, threads=2)
        s = qsd.train(cfg, env_fn=make, mapping=mapping)
        assert s["finished"]
        runs.append(records(Path(s["run_dir"])))
    assert runs[0] == runs[1]  # same config + seed -> same archive, with 2 threads
    for r in runs[0]:  # `lean` normalized by its `in [-0.21, 0.21]`, `still` a fraction
        assert 0 <= r["bd"][0] <= 1 and 0 <= r["bd"][1] <= 1, r


class Exploding(gym.Wrapper):
    def __init__(self, env, at):
        super().__init__(env)
        self.at, self.t = at, 0

    def step(self, a):
        self.t += 1
        if self.t == self.at:
            raise ZeroDivisionError("the env's own bug")
        return self.env.step(a)


def test_an_env_exception_arrives_as_qsd_env_error(tmp_path):
    cfg = config(tmp_path, "boom", ROOT / "bd_specs" / "cartpole.bd")
    with pytest.raises(qsd.EnvError) as info:
        qsd.train(cfg, env_fn=lambda: Exploding(gym.make("CartPole-v1"), at=7))
    err = info.value
    assert isinstance(err.__cause__, ZeroDivisionError)
    text = str(err)
    assert "agent 0's envs: env 0 raised ZeroDivisionError in env.step at step 7 of its episode" in text
    assert isinstance(err, qsd.TrainError)
    # the interpreter goes on, and a later run is unaffected
    assert qsd.check(ROOT / "bd_specs" / "cartpole.bd").bds


def test_bad_envs_and_mappings_are_clear_errors(tmp_path):
    cfg = config(tmp_path, "bad", ROOT / "bd_specs" / "cartpole.bd")
    with pytest.raises(ValueError, match=r"observation space is Dict.*1-D Box.*FlattenObservation"):
        qsd.train(cfg, env_fn=_dict_obs_env)
    with pytest.raises(TypeError, match="env_fn must return one Gymnasium env .*or a gymnasium.vector.VectorEnv"):
        qsd.train(cfg, env_fn=lambda: object())
    def broken():
        raise KeyError("x")

    with pytest.raises(qsd.EnvError, match=r"raised KeyError in env_fn\(\)"):
        qsd.train(cfg, env_fn=broken)
    own = config(tmp_path, "own", inline_spec(tmp_path))
    with pytest.raises(ValueError, match="pole, upright need mapping="):
        qsd.train(own, env_fn=lambda: Upright(gym.make("CartPole-v1")))
    with pytest.raises(ValueError, match="no source for stream.*upright"):
        qsd.train(own, env_fn=lambda: Upright(gym.make("CartPole-v1")), mapping={"pole": "obs[2]"})
    with pytest.raises(qsd.TrainError, match="stream `upright` of env 0 at vector step 1 is 0.5, expected a bool"):
        qsd.train(
            own,
            env_fn=lambda: Upright(gym.make("CartPole-v1")),
            mapping=lambda s: {"pole": s.next_obs[2], "upright": 0.5},
        )
    noisy = config(tmp_path, "noisy", ROOT / "bd_specs" / "cartpole.bd", extra="")
    noisy.write_text(noisy.read_text().replace("num_envs: 4", "num_envs: 4\n  reset_noise: 0.1"))
    with pytest.raises(qsd.TrainError, match="does not take option `reset_noise`"):
        qsd.train(noisy, env_fn=lambda: gym.make("CartPole-v1"))
    with pytest.raises(qsd.TrainError, match="no-such.yaml"):
        qsd.train(tmp_path / "no-such.yaml")


def _dict_obs_env():
    class DictObs(gym.ObservationWrapper):
        def __init__(self, env):
            super().__init__(env)
            self.observation_space = gym.spaces.Dict({"o": env.observation_space})

        def observation(self, o):
            return {"o": o}

    return DictObs(gym.make("CartPole-v1"))
