"""qsd.gym on real Gymnasium CartPole episodes: info["bd"] equals Spec.evaluate on the recorded streams."""

import gymnasium as gym
import numpy as np
import pytest

import qsd
from qsd.gym import BDVectorWrapper, BDWrapper
from conftest import ROOT

SPEC = ROOT / "bd_specs" / "cartpole.bd"


def record(streams, obs, action, reward, next_obs):
    # Written out here, independently of qsd.gym's mapping: the schema's docs.
    streams["action"].append(action)
    streams["reward"].append(reward)
    streams["obs"].append(np.asarray(obs, np.float64))
    streams["x"].append(float(next_obs[0]))
    streams["theta"].append(float(next_obs[2]))


def as_arrays(streams):
    return {k: np.asarray(v) for k, v in streams.items()}


def test_info_bd_equals_evaluate_on_a_real_cartpole_episode():
    spec = qsd.check(SPEC)
    env = BDWrapper(gym.make("CartPole-v1"), spec)
    rng = np.random.default_rng(0)
    for episode in range(3):
        obs, _ = env.reset(seed=episode)
        streams = {k: [] for k in spec.streams}
        while True:
            action = int(rng.integers(2)) if episode else int(obs[2] > 0)
            nxt, reward, term, trunc, info = env.step(action)
            record(streams, obs, action, reward, nxt)
            obs = nxt
            if term or trunc:
                break
        expected = spec.evaluate(as_arrays(streams), [len(streams["x"])])[0]
        assert info["bd"].tolist() == expected.tolist()


def test_features_in_obs():
    env = BDWrapper(gym.make("CartPole-v1"), SPEC, features_in_obs=True)
    obs, _ = env.reset(seed=1)
    assert env.observation_space.shape == obs.shape == (4 + env.encoder.num_features,)
    obs, *_ = env.step(1)
    assert env.observation_space.contains(obs)
    assert obs[4] > 0  # the progress feature moved


def test_vector_wrapper_matches_evaluate_per_env():
    spec = qsd.check(SPEC)
    n = 3
    env = BDVectorWrapper(gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="sync"), spec)
    obs, _ = env.reset(seed=4)
    rng = np.random.default_rng(1)
    streams = [{k: [] for k in spec.streams} for _ in range(n)]
    resetting = np.zeros(n, bool)
    checked = 0
    for _ in range(300):
        actions = rng.integers(0, 2, size=n)
        nxt, reward, term, trunc, info = env.step(actions)
        for i in np.flatnonzero(~resetting):
            record(streams[i], obs[i], int(actions[i]), float(reward[i]), nxt[i])
        done = (term | trunc) & ~resetting
        for i in np.flatnonzero(done):
            assert info["_bd"][i]
            expected = spec.evaluate(as_arrays(streams[i]), [len(streams[i]["x"])])[0]
            assert info["bd"][i].tolist() == expected.tolist()
            streams[i] = {k: [] for k in spec.streams}
            checked += 1
        if "bd" in info:
            assert np.isnan(info["bd"][~info["_bd"]]).all()
        resetting = done  # NEXT_STEP autoreset: the next step of a finished env is its reset
        obs = nxt
    assert checked >= n


def test_a_spec_without_a_mapping_needs_one():
    inline = "streams { speed: number }\nbd s = mean(speed)\n"
    with pytest.raises(ValueError, match="mapping="):
        BDWrapper(gym.make("CartPole-v1"), inline)
    env = BDWrapper(gym.make("CartPole-v1"), inline, mapping=lambda s: {"speed": s.next_obs[1]})
    env.reset(seed=0)
    for _ in range(600):
        *_, term, trunc, info = env.step(0)
        if term or trunc:
            break
    assert "bd" in info and info["bd"].shape == (1,)
