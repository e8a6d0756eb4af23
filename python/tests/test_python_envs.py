"""qsd.train on a Gymnasium vector env from env_fn, Ctrl-C during qsd.train,
and qsd.rollout / qsd.cross_eval of a Python-env run."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import qsd
from conftest import ROOT
from test_train import config, records

MODES = {
    "next_step": gym.vector.AutoresetMode.NEXT_STEP,
    "same_step": gym.vector.AutoresetMode.SAME_STEP,
    "disabled": gym.vector.AutoresetMode.DISABLED,
}


def vector_cartpole(mode):
    def make():
        return gym.vector.SyncVectorEnv(
            [lambda: gym.make("CartPole-v1") for _ in range(4)], autoreset_mode=MODES[mode]
        )

    return make


@pytest.mark.parametrize("limit", [None, 20])
def test_a_vector_env_is_one_agents_batch_in_every_autoreset_mode(tmp_path, limit):
    """A SyncVectorEnv of 4 CartPoles per agent trains the run that 4 single
    envs do, bit for bit, whatever its autoreset mode: an ended sub-env is
    reset at once (by the vector env under SAME_STEP, by reset_mask under
    NEXT_STEP and DISABLED and at the config's max_episode_steps)."""
    bd = ROOT / "bd_specs" / "cartpole.bd"
    extra = "" if limit is None else f"  max_episode_steps: {limit}\n"

    def cfg(name):
        path = config(tmp_path, name, bd)
        path.write_text(path.read_text().replace("  num_envs: 4\n", "  num_envs: 4\n" + extra))
        return path

    single = qsd.train(cfg("single"), env_fn=lambda: gym.make("CartPole-v1"))
    want = records(Path(single["run_dir"]))
    assert want
    if limit is not None:  # the limit cut episodes: returns of at most 20
        assert all(r["quality"] <= limit for r in want)
    for mode in MODES:
        s = qsd.train(cfg(mode), env_fn=vector_cartpole(mode))
        assert s["finished"] and s["steps"] == single["steps"], mode
        assert records(Path(s["run_dir"])) == want, mode


def test_a_vector_env_of_the_wrong_size_is_named(tmp_path):
    cfg = config(tmp_path, "wrong", ROOT / "bd_specs" / "cartpole.bd")
    with pytest.raises(ValueError, match=r"vector env of 2 envs; the config's env.num_envs is 4"):
        qsd.train(cfg, env_fn=lambda: gym.make_vec("CartPole-v1", num_envs=2, vectorization_mode="sync"))


# The child gets Python's own SIGINT handler whatever it inherited: a
# process started from a non-interactive shell's background job inherits
# SIGINT ignored, and Python then installs no handler (found when the suite
# ran under `.ci/run &`: the interrupt never arrived).
SCRIPT = """
import json, signal, sys
import gymnasium as gym, qsd
signal.signal(signal.SIGINT, signal.default_int_handler)
env_fn = (lambda: gym.make("CartPole-v1")) if sys.argv[2] == "gym" else None
try:
    qsd.train(sys.argv[1], env_fn=env_fn)
except KeyboardInterrupt as e:
    print(json.dumps({"message": str(e), "summary": e.summary}), flush=True)
    sys.exit(130)
print("finished", flush=True)
"""


@pytest.mark.parametrize("envs", ["builtin", "gym"])
def test_ctrl_c_stops_qsd_train_with_a_resume_point_and_the_run_resumes(tmp_path, envs):
    """SIGINT to a process in qsd.train (a built-in env, or envs of env_fn)
    raises KeyboardInterrupt there once the run has stopped, saying where
    it can resume; qsd.train(resume=) then continues from that point."""
    cfg = config(tmp_path, "long", ROOT / "bd_specs" / "cartpole.bd")
    cfg.write_text(cfg.read_text().replace("total_steps: 1024", "total_steps: 10000000"))
    script = tmp_path / "train.py"
    script.write_text(SCRIPT)
    env = {**os.environ, "PYTHONPATH": str(ROOT / "python" / "tests")}
    proc = subprocess.Popen(
        [sys.executable, str(script), str(cfg), envs], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env
    )
    run = tmp_path / "runs" / "long"
    deadline = time.time() + 300
    while not (run / "state" / "state.json").exists():  # its first resume point
        assert proc.poll() is None, proc.communicate()
        assert time.time() < deadline, "no resume point after 300 s"
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, (out, err)
    said = json.loads(out.strip().splitlines()[-1])
    s = said["summary"]
    assert s["interrupted"] and not s["finished"]
    assert s["resume_point"] >= 512 and s["steps"] >= s["resume_point"]
    assert f"continues it from its resume point at step {s['resume_point']}" in said["message"]
    assert not (run / "lock").exists()
    # The run resumes from there (two more updates of 4 envs x 64 steps).
    env_fn = (lambda: gym.make("CartPole-v1")) if envs == "gym" else None
    again = qsd.train(cfg, env_fn=env_fn, resume=run, stop_after=2)
    assert again["steps"] == s["resume_point"] + 2 * 256 and not again["interrupted"]
    steps = [r["step"] for r in records(run)]
    assert steps == sorted(steps) and steps[-1] <= s["resume_point"] + 512


def test_rollout_and_cross_eval_of_a_python_env_run(tmp_path):
    """A run of qsd.train(env_fn=…) played again through env_fn: the
    episodes' BDs are the exact evaluator's on the recorded trajectory, the
    same seed plays the same episodes, and cross_eval writes a run directory
    qsd.score reads."""
    bd = ROOT / "bd_specs" / "cartpole.bd"
    make = lambda: gym.make("CartPole-v1")  # noqa: E731
    s = qsd.train(config(tmp_path, "played", bd), env_fn=make)
    run = Path(s["run_dir"])
    last = max(r["step"] for r in records(run))
    out = tmp_path / "a1.npz"
    r = qsd.rollout(run, 1, last, make, episodes=3, seed=7, out=out)
    assert r["checkpoint"].endswith(f"ckpt/a1_s{last}.safetensors")
    assert len(r["returns"]) == 3 and sum(r["episode_lengths"]) == r["steps"]
    # CartPole pays 1 per step: each return is its episode's length.
    assert r["returns"] == [float(n) for n in r["episode_lengths"]]
    spec = qsd.check(bd)
    assert r["bd_names"] == spec.columns
    assert np.array_equal(np.array(r["bd"]), spec.evaluate_file(out))
    assert qsd.rollout(run, 1, last, make, episodes=3, seed=7)["bd"] == r["bd"]
    # Agent 0's last checkpoint by default; a missing step is named.
    assert qsd.rollout(run, 0, env_fn=make)["checkpoint"].endswith(f"a0_s{last}.safetensors")
    with pytest.raises(ValueError, match=r"agent 0 has no checkpoint at step 3 \(its steps"):
        qsd.rollout(run, 0, 3, make)
    # Cross-evaluation under another spec with its own streams.
    other = tmp_path / "lean.bd"
    other.write_text(textwrap.dedent(
        """
        streams {
          action: discrete { LEFT, RIGHT }
          reward: number
          obs: vector(4)
          pole: number
        }
        bd lean = clamp(mean(pole), -0.21, 0.21) in [-0.21, 0.21]
        """
    ))
    ce = tmp_path / "played-ce"
    line = qsd.cross_eval(run, other, ce, make, {"pole": "next_obs[2]"}, episodes=2)
    assert "re-evaluated" in line
    crossed = records(ce)
    assert len(crossed) == len(records(run))
    assert all(0 <= c["bd"][0] <= 1 for c in crossed)
    assert qsd.score(ce / "archive.jsonl", ce / "config.yaml", samples=5)["intervals"]


def test_a_config_without_diversity_says_what_to_write(tmp_path):
    cfg = config(tmp_path, "nodiv", ROOT / "bd_specs" / "cartpole.bd")
    cfg.write_text(cfg.read_text().replace("diversity:\n  measure: mean_pairwise\n", ""))
    with pytest.raises(qsd.TrainError) as info:
        qsd.train(cfg, env_fn=lambda: gym.make("CartPole-v1"))
    text = str(info.value)
    assert "nodiv.yaml:" in text and "has no `diversity:` section" in text
    assert "diversity:\n      measure: mean_pairwise" in text


def test_the_specs_warnings_come_as_python_warnings_before_the_run(tmp_path):
    """`qsd check`'s warnings of the run's spec (here a normalized BD that
    may leave [0, 1]) are UserWarnings at the caller's line, before the run,
    so they print in order with a traceback of the run."""
    spec = tmp_path / "wide.bd"
    spec.write_text("env cartpole\nbd wide = mean(x) in [-1, 1]\n")
    cfg = config(tmp_path, "wide", spec)
    with pytest.warns(UserWarning) as caught:
        with pytest.raises(qsd.EnvError):
            qsd.train(cfg, env_fn=_raises_at_once)
    texts = [str(w.message) for w in caught]
    assert any("bd::range-outside" in t and "wide.bd" in t for t in texts), texts
    assert all(w.filename == __file__ for w in caught), [w.filename for w in caught]


def _raises_at_once():
    raise RuntimeError("no env here")
