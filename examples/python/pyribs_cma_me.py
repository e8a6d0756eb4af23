"""CMA-ME (pyribs) on Gymnasium CartPole with linear policies, the measures
coming from a `.bd` spec (bd_specs/cartpole_style.bd: where the cart
balances, and how often the push flips).

Every solution is a linear policy (action = [obs, 1] . w > 0). Its objective
is the episode return, its measures the spec's BDs, which qsd.gym.BDWrapper
puts into info["bd"] when the episode ends; the archive's grid spans the
ranges that `qsd check` infers for those BDs. Writes the archive heatmap
(pyribs' grid_archive_heatmap) to --out.

    .venv/bin/python examples/python/pyribs_cma_me.py --iterations 100 --out runs/cma_me.png
"""

import argparse
import time
from pathlib import Path

import gymnasium as gym
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from ribs.archives import GridArchive
from ribs.emitters import EvolutionStrategyEmitter
from ribs.schedulers import Scheduler
from ribs.visualize import grid_archive_heatmap

import qsd
from qsd.gym import BDWrapper

ROOT = Path(__file__).resolve().parents[2]


def rollout(env, w, seed):
    """One episode of the linear policy; returns (return, BD vector)."""
    obs, _ = env.reset(seed=seed)
    total = 0.0
    while True:
        action = int(np.dot(w[:4], obs) + w[4] > 0)
        obs, reward, term, trunc, info = env.step(action)
        total += reward
        if term or trunc:
            return total, info["bd"]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--spec", default=str(ROOT / "bd_specs" / "cartpole_style.bd"))
    ap.add_argument("--iterations", type=int, default=100)
    ap.add_argument("--emitters", type=int, default=4)
    ap.add_argument("--batch", type=int, default=12)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="cma_me_heatmap.png")
    args = ap.parse_args()

    spec = qsd.check(args.spec, schema="cartpole")
    ranges = [tuple(b["range"]) for b in spec.bds]
    assert len(ranges) == 2 and np.isfinite(ranges).all(), ranges
    env = BDWrapper(gym.make("CartPole-v1"), spec)

    archive = GridArchive(solution_dim=5, dims=[25, 25], ranges=ranges, seed=args.seed)
    emitters = [
        EvolutionStrategyEmitter(archive, x0=np.zeros(5), sigma0=0.5, batch_size=args.batch, seed=args.seed + i)
        for i in range(args.emitters)
    ]
    scheduler = Scheduler(archive, emitters)
    start = time.perf_counter()
    for it in range(1, args.iterations + 1):
        solutions = scheduler.ask()
        results = [rollout(env, w, seed=args.seed + it) for w in solutions]
        objective = np.array([r for r, _ in results])
        measures = np.array([bd for _, bd in results])
        # The spec's inferred ranges bound its BDs: the archive's grid covers them all.
        lo, hi = np.array(ranges).T
        assert ((measures >= lo) & (measures <= hi)).all()
        scheduler.tell(objective, measures)
        if it % 10 == 0 or it == args.iterations:
            s = archive.stats
            print(
                f"iter {it:4d}  cells {s.num_elites:4d}  coverage {s.coverage:.3f}  "
                f"best {s.obj_max:6.1f}  qd {s.qd_score:9.1f}  {time.perf_counter() - start:6.1f}s",
                flush=True,
            )
    fig, ax = plt.subplots(figsize=(6, 5))
    grid_archive_heatmap(archive, ax=ax, vmin=0, vmax=500)
    names = [b["name"] for b in spec.bds]
    ax.set_xlabel(names[0])
    ax.set_ylabel(names[1])
    ax.set_title(f"CMA-ME on CartPole-v1, measures from {Path(args.spec).name}")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=100, bbox_inches="tight")
    print(f"wrote {args.out} ({time.perf_counter() - start:.1f}s)")


if __name__ == "__main__":
    main()
