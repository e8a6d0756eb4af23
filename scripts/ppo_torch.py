#!/usr/bin/env python3
"""A CleanRL-style PyTorch PPO (the semantics of CleanRL's ppo.py and
ppo_atari.py; this is its own code): the peer that scripts/bench-ppo runs
beside `qsd train` (method independent, population 1).

Same algorithm and defaults as qsd's `ppo:` section: rollouts of
`--rollout-steps` per env over `--num-envs` Gymnasium envs, GAE(γ, λ),
`--epochs` passes of shuffled mini-batches with the advantage standardized
per mini-batch, the clipped surrogate (clip 0.2), c1 · the unclipped value
MSE, the entropy bonus, one global gradient-norm clip and Adam (eps 1e-5, no
learning-rate annealing); a time-limit cut (`truncated` without
`terminated`) adds γ·V(s_T) to that step's reward (qsd's
`bootstrap_truncated`). `--reward-shaping log` is Table 10's
log(|r| + 1) · (2·1[r ≥ 0] − 1[r < 0]), qsd's `reward_shaping: log`.

Networks: CartPole (any vector obs) a policy and a value MLP (`--hidden`,
tanh); `ALE/...` the Nature CNN shared by a linear policy and value head
(qsd's `network: { kind: nature_cnn }` with its default shared trunk), on
Gymnasium's ALE/<Game>-v5 at frameskip 1 + AtariPreprocessing(frame_skip 4,
no no-op starts, 84×84 grayscale, max-pooled) + a 4-frame stack, sticky
actions 0.25: the preprocessing of qsd's atari envs (docs/environments.md).
qsd also trains a BD estimator V_B on the same trunk; the peer has none, so
it does less work per update. One thread (torch and BLAS).

Prints one JSON summary line at the end: env steps, env steps/s of the
whole loop, the time split (env / inference / learn), the mean return of
the last `--window` episodes and the peak RSS.
"""

import argparse
import json
import os
import resource
import time

for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(var, "1")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
import torch.nn as nn  # noqa: E402


def parse_args():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env-id", default="CartPole-v1")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--total-steps", type=int, default=20_000, help="env steps")
    p.add_argument("--num-envs", type=int, default=8)
    p.add_argument("--rollout-steps", type=int, default=128)
    p.add_argument("--learning-rate", type=float, default=2.5e-4)
    p.add_argument("--minibatch-size", type=int, default=256)
    p.add_argument("--epochs", type=int, default=4)
    p.add_argument("--gamma", type=float, default=0.99)
    p.add_argument("--gae-lambda", type=float, default=0.95)
    p.add_argument("--clip", type=float, default=0.2)
    p.add_argument("--value-coef", type=float, default=0.5)
    p.add_argument("--entropy-coef", type=float, default=0.01)
    p.add_argument("--max-grad-norm", type=float, default=0.5)
    p.add_argument("--adam-eps", type=float, default=1e-5)
    p.add_argument("--reward-shaping", choices=["none", "log"], default="none")
    p.add_argument("--hidden", type=int, nargs="+", default=[64, 64])
    p.add_argument("--sticky", type=float, default=0.25)
    p.add_argument("--window", type=int, default=20)
    p.add_argument("--threads", type=int, default=1)
    return p.parse_args()


def make_env(env_id, sticky):
    def thunk():
        if not env_id.startswith("ALE/"):
            return gym.make(env_id)
        import ale_py

        gym.register_envs(ale_py)
        env = gym.make(env_id, frameskip=1, repeat_action_probability=sticky)
        env = gym.wrappers.AtariPreprocessing(env, noop_max=0, frame_skip=4, screen_size=84)
        return gym.wrappers.FrameStackObservation(env, 4)

    return thunk


def mlp(inp, hidden, out):
    layers, width = [], inp
    for h in hidden:
        layers += [nn.Linear(width, h), nn.Tanh()]
        width = h
    return nn.Sequential(*layers, nn.Linear(width, out))


class NatureCnn(nn.Module):
    def __init__(self, frames):
        super().__init__()
        self.net = nn.Sequential(
            nn.Conv2d(frames, 32, 8, stride=4), nn.ReLU(),
            nn.Conv2d(32, 64, 4, stride=2), nn.ReLU(),
            nn.Conv2d(64, 64, 3, stride=1), nn.ReLU(),
            nn.Flatten(), nn.Linear(3136, 512), nn.ReLU())

    def forward(self, x):
        return self.net(x / 255.0)


class Agent(nn.Module):
    def __init__(self, obs_shape, actions, hidden):
        super().__init__()
        if len(obs_shape) == 3:
            self.trunk = NatureCnn(obs_shape[0])
            self.policy, self.value = nn.Linear(512, actions), nn.Linear(512, 1)
        else:
            self.trunk = nn.Identity()
            self.policy = mlp(obs_shape[0], hidden, actions)
            self.value = mlp(obs_shape[0], hidden, 1)

    def dist_value(self, obs):
        h = self.trunk(obs)
        return torch.distributions.Categorical(logits=self.policy(h)), self.value(h).squeeze(-1)


def shape_log(r):
    m = np.log1p(np.abs(r))
    return np.where(r >= 0, 2.0 * m, -m)


def main():
    a = parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(a.seed)
    envs = gym.vector.SyncVectorEnv([make_env(a.env_id, a.sticky)] * a.num_envs,
                                    autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    obs_shape = envs.single_observation_space.shape
    agent = Agent(obs_shape, int(envs.single_action_space.n), a.hidden)
    opt = torch.optim.Adam(agent.parameters(), lr=a.learning_rate, eps=a.adam_eps)
    n, t_len = a.num_envs, a.rollout_steps
    obs_buf = torch.zeros((t_len, n) + obs_shape)
    act_buf, logp_buf = torch.zeros((t_len, n), dtype=torch.long), torch.zeros((t_len, n))
    rew_buf, done_buf, val_buf = (torch.zeros((t_len, n)) for _ in range(3))
    obs, _ = envs.reset(seed=a.seed)
    obs = torch.as_tensor(obs, dtype=torch.float32)
    ep_ret, returns = np.zeros(n), []
    steps, times = 0, {"env": 0.0, "inference": 0.0, "learn": 0.0}
    start = time.perf_counter()
    while steps < a.total_steps:
        for t in range(t_len):
            t0 = time.perf_counter()
            with torch.no_grad():
                dist, v = agent.dist_value(obs)
                action = dist.sample()
            t1 = time.perf_counter()
            nxt, r, term, trunc, info = envs.step(action.numpy())
            t2 = time.perf_counter()
            times["inference"] += t1 - t0
            times["env"] += t2 - t1
            ep_ret += r
            for k in np.flatnonzero(term | trunc):
                returns.append(float(ep_ret[k]))
                ep_ret[k] = 0.0
            shaped = shape_log(r) if a.reward_shaping == "log" else r.astype(np.float64)
            cut = trunc & ~term
            if cut.any():
                final = torch.as_tensor(np.stack(info["final_obs"][cut]), dtype=torch.float32)
                with torch.no_grad():
                    shaped[cut] += a.gamma * agent.dist_value(final)[1].numpy()
            times["inference"] += time.perf_counter() - t2
            obs_buf[t], act_buf[t], logp_buf[t], val_buf[t] = obs, action, dist.log_prob(action), v
            rew_buf[t] = torch.as_tensor(shaped, dtype=torch.float32)
            done_buf[t] = torch.as_tensor(term | trunc, dtype=torch.float32)
            obs = torch.as_tensor(nxt, dtype=torch.float32)
        steps += t_len * n
        t0 = time.perf_counter()
        update(a, agent, opt, obs, obs_buf, act_buf, logp_buf, rew_buf, done_buf, val_buf)
        times["learn"] += time.perf_counter() - t0
    wall = time.perf_counter() - start
    busy = sum(times.values())
    tail = returns[-a.window:]
    print(json.dumps({"summary": {
        "env_id": a.env_id, "seed": a.seed, "env_steps": steps, "wall_s": wall,
        "env_steps_per_s": steps / wall, "episodes": len(returns),
        "final_return": float(np.mean(tail)) if tail else None,
        "share": {k: v / busy for k, v in times.items()},
        "seconds": times,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "torch": torch.__version__, "threads": torch.get_num_threads()}}))


def update(a, agent, opt, last_obs, obs_buf, act_buf, logp_buf, rew_buf, done_buf, val_buf):
    t_len, n = rew_buf.shape
    with torch.no_grad():
        next_v = agent.dist_value(last_obs)[1]
        adv = torch.zeros_like(rew_buf)
        gae = torch.zeros(n)
        for t in reversed(range(t_len)):
            nv = next_v if t == t_len - 1 else val_buf[t + 1]
            live = 1.0 - done_buf[t]
            delta = rew_buf[t] + a.gamma * nv * live - val_buf[t]
            gae = delta + a.gamma * a.gae_lambda * live * gae
            adv[t] = gae
        ret = adv + val_buf
    b_obs = obs_buf.reshape((-1,) + obs_buf.shape[2:])
    b_act, b_logp = act_buf.reshape(-1), logp_buf.reshape(-1)
    b_adv, b_ret = adv.reshape(-1), ret.reshape(-1)
    total = t_len * n
    for _ in range(a.epochs):
        perm = torch.randperm(total)
        for s in range(0, total, a.minibatch_size):
            mb = perm[s:s + a.minibatch_size]
            dist, v = agent.dist_value(b_obs[mb])
            log_ratio = dist.log_prob(b_act[mb]) - b_logp[mb]
            ratio = log_ratio.exp()
            mb_adv = b_adv[mb]
            if len(mb) > 1:
                mb_adv = (mb_adv - mb_adv.mean()) / (mb_adv.std() + 1e-8)
            pg = -torch.min(ratio * mb_adv, ratio.clamp(1 - a.clip, 1 + a.clip) * mb_adv).mean()
            vloss = ((v - b_ret[mb]) ** 2).mean()
            loss = pg + a.value_coef * vloss - a.entropy_coef * dist.entropy().mean()
            opt.zero_grad()
            loss.backward()
            if a.max_grad_norm > 0:
                nn.utils.clip_grad_norm_(agent.parameters(), a.max_grad_norm)
            opt.step()


if __name__ == "__main__":
    main()
