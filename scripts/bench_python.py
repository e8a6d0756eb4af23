"""Python side of scripts/bench-python (issue 14), each figure beside its
baseline in the same run:

1. Spec.evaluate on the 10M-step Atari-like NPZ of scripts/bench_eval_numpy.py
   (arrays already in memory, compute only, best of 3) vs NumPy computing the
   same five BDs of bd_specs/atari.bd on the same arrays. The Rust
   evaluator's time on the same file comes from `cargo bench` (the caller).
2. The wrappers' overhead per env.step on Gymnasium CartPole-v1: a bare env,
   BDWrapper, and BDVectorWrapper over 8 envs (per env step), in µs.

Usage: bench_python.py NPZ   (RAYON_NUM_THREADS=1 for the 1-thread comparison)
"""

import os
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import qsd
from qsd.gym import BDVectorWrapper, BDWrapper

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
import bench_eval_numpy  # noqa: E402


def best_of(n, f):
    best, out = float("inf"), None
    for _ in range(n):
        t = time.perf_counter()
        out = f()
        best = min(best, time.perf_counter() - t)
    return best, out


def evaluator(npz):
    spec = qsd.check(ROOT / "bd_specs" / "atari.bd")
    with np.load(npz) as z:
        action, lengths = z["action"], z["episode_lengths"]
    steps = int(lengths.sum())
    t_qsd, ours = best_of(3, lambda: spec.evaluate({"action": action}, lengths))
    t_np, theirs = best_of(3, lambda: bench_eval_numpy.bds(action, lengths))
    np.testing.assert_allclose(ours, theirs, rtol=1e-12)
    threads = os.environ.get("RAYON_NUM_THREADS", "all")
    print(f"Spec.evaluate ({threads} thread(s)) on {npz}: {t_qsd:.4f} s, {steps / t_qsd / 1e6:.1f} Msteps/s")
    print(f"numpy, same arrays:  {t_np:.4f} s, {steps / t_np / 1e6:.1f} Msteps/s  ->  Spec.evaluate is {t_np / t_qsd:.1f}x NumPy")


def per_step(env, steps, vector=False):
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    n = env.num_envs if vector else 1
    actions = rng.integers(0, 2, size=(steps, n))
    t = time.perf_counter()
    for a in actions:
        env.step(a if vector else int(a[0]))
    return (time.perf_counter() - t) / (steps * n) * 1e6


def wrappers(steps=20000):
    spec = qsd.check(ROOT / "bd_specs" / "cartpole.bd")
    for _ in range(2):  # the second round is the one reported (warm caches)
        bare = per_step(gym.make("CartPole-v1"), steps)
        wrapped = per_step(BDWrapper(gym.make("CartPole-v1"), spec), steps)
        vbare = per_step(gym.make_vec("CartPole-v1", num_envs=8, vectorization_mode="sync"), steps // 8, True)
        vwrapped = per_step(
            BDVectorWrapper(gym.make_vec("CartPole-v1", num_envs=8, vectorization_mode="sync"), spec),
            steps // 8,
            True,
        )
    print(f"CartPole-v1 env.step: bare {bare:.1f} us, BDWrapper {wrapped:.1f} us (+{wrapped - bare:.1f} us)")
    print(
        f"CartPole-v1 x8 sync vector, per env step: bare {vbare:.1f} us, "
        f"BDVectorWrapper {vwrapped:.1f} us (+{vwrapped - vbare:.1f} us)"
    )


if __name__ == "__main__":
    evaluator(sys.argv[1])
    wrappers()
