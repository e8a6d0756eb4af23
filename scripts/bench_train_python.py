"""Env steps/s of one short QSD-PBT run on CartPole, three ways, side by side
in one process (issue 14): qsd.train on Gymnasium's CartPole-v1 through
env_fn=, qsd.train on the built-in `cartpole`, and `qsd train` (the CLI
binary QSD_BIN, default target/release/qsd) on the built-in, same config.
Each run's metrics.jsonl splits its time into env / inference / encoder /
learn seconds (summed over agents).

Usage: bench_train_python.py [TOTAL_STEPS]   (with the release wheel on PYTHONPATH)
"""

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import gymnasium as gym

import qsd

ROOT = Path(__file__).resolve().parents[1]


def config(out: Path, name: str, steps: int) -> Path:
    path = out / f"{name}.yaml"
    path.write_text(
        f"""env: {{ id: cartpole, num_envs: 8 }}
bd: {ROOT / "bd_specs" / "cartpole.bd"}
diversity: {{ measure: mean_pairwise }}
method: qsd-pbt
population: 2
total_steps: {steps}
seed: 0
threads: 1
out_dir: {out / "runs"}
ppo: {{ rollout_steps: 128, minibatch_size: 256, update_epochs: 4 }}
archive: {{ every: {steps}, eval_episodes: 1 }}
"""
    )
    return path


def phases(run_dir: Path) -> dict:
    total = {"env": 0.0, "inference": 0.0, "encoder": 0.0, "learn": 0.0}
    for line in (run_dir / "metrics.jsonl").read_text().splitlines():
        t = json.loads(line).get("seconds") or {}
        for k in total:
            total[k] += t.get(k, 0.0)
    return total


def report(label: str, steps: int, seconds: float, run_dir: Path):
    p = phases(run_dir)
    split = ", ".join(f"{k} {v:.2f}s" for k, v in p.items())
    print(f"{label:44s} {steps / seconds:9.0f} env steps/s  ({seconds:.2f} s wall; {split})")


def main():
    steps = int(sys.argv[1]) if len(sys.argv) > 1 else 16384
    total = 2 * steps  # two agents
    with tempfile.TemporaryDirectory() as d:
        out = Path(d)
        t = time.perf_counter()
        s = qsd.train(config(out, "gym", steps), env_fn=lambda: gym.make("CartPole-v1"))
        report("qsd.train, env_fn=gym CartPole-v1", total, time.perf_counter() - t, Path(s["run_dir"]))
        t = time.perf_counter()
        s = qsd.train(config(out, "builtin", steps))
        report("qsd.train, built-in cartpole", total, time.perf_counter() - t, Path(s["run_dir"]))
        binary = os.environ.get("QSD_BIN", str(ROOT / "target" / "release" / "qsd"))
        t = time.perf_counter()
        subprocess.run([binary, "train", str(config(out, "cli", steps)), "--quiet"], check=True)
        report(f"qsd train (CLI {Path(binary).name}), built-in cartpole", total, time.perf_counter() - t, out / "runs" / "cli")


if __name__ == "__main__":
    main()
