#!/usr/bin/env python3
"""A CleanRL-style PyTorch TD3 (the semantics of CleanRL's
td3_continuous_action.py; this is its own code) on Gymnasium's Hopper-v5: the
peer that scripts/bench-td3 runs side by side with `qsd train` (backbone: td3).

Same algorithm and defaults as qsd's `td3:` section (Table 9 of the paper
where qsd follows it): 256-256 ReLU actor and twin critics, Adam 3e-4, tau
0.005, gamma 0.99, Gaussian exploration noise 0.1 and target smoothing noise
0.1 clipped at 0.5 (both in units of the half action range), policy delay 2,
uniform random actions for the first `learning_starts` steps, one gradient
step per env step after them, a replay buffer sampled uniformly with
replacement, and a time-limit cut (`truncated`) bootstraps from the true next
observation: only `terminated` stops it. One thread (torch and BLAS).

Prints one JSON line per finished episode ({"episode": k, "step": t,
"return": R, "length": n}) and, at the end, one summary line
({"summary": ...}) with the mean return of the last `--window` episodes,
env steps/s of the whole loop and the time split (env / inference / learn).
"""

import argparse
import json
import os
import time

# One thread before torch and numpy load their BLAS pools.
for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(var, "1")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
import torch.nn as nn  # noqa: E402
import torch.nn.functional as F  # noqa: E402


def parse_args():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env-id", default="Hopper-v5")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--total-steps", type=int, default=10_000)
    p.add_argument("--learning-starts", type=int, default=1_000)
    p.add_argument("--batch-size", type=int, default=256)
    p.add_argument("--buffer-size", type=int, default=1_000_000)
    p.add_argument("--learning-rate", type=float, default=3e-4)
    p.add_argument("--gamma", type=float, default=0.99)
    p.add_argument("--tau", type=float, default=0.005)
    p.add_argument("--exploration-noise", type=float, default=0.1)
    p.add_argument("--policy-noise", type=float, default=0.1)
    p.add_argument("--noise-clip", type=float, default=0.5)
    p.add_argument("--policy-delay", type=int, default=2)
    p.add_argument("--hidden", type=int, nargs="+", default=[256, 256])
    p.add_argument("--window", type=int, default=20,
                   help="episodes in the final-return mean (qsd's monitor.window)")
    p.add_argument("--threads", type=int, default=1)
    return p.parse_args()


def mlp(inp, hidden, out):
    layers, width = [], inp
    for h in hidden:
        layers += [nn.Linear(width, h), nn.ReLU()]
        width = h
    layers.append(nn.Linear(width, out))
    return nn.Sequential(*layers)


class Actor(nn.Module):
    """Deterministic policy: tanh squashed to the action bounds."""

    def __init__(self, obs_dim, act_dim, hidden, low, high):
        super().__init__()
        self.body = mlp(obs_dim, hidden, act_dim)
        self.register_buffer("scale", torch.tensor((high - low) / 2.0, dtype=torch.float32))
        self.register_buffer("bias", torch.tensor((high + low) / 2.0, dtype=torch.float32))

    def forward(self, obs):
        return torch.tanh(self.body(obs)) * self.scale + self.bias


class Critic(nn.Module):
    def __init__(self, obs_dim, act_dim, hidden):
        super().__init__()
        self.body = mlp(obs_dim + act_dim, hidden, 1)

    def forward(self, obs, act):
        return self.body(torch.cat([obs, act], 1))


class Replay:
    """A ring buffer of transitions; uniform sampling with replacement."""

    def __init__(self, capacity, obs_dim, act_dim, rng):
        self.obs = np.zeros((capacity, obs_dim), np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), np.float32)
        self.act = np.zeros((capacity, act_dim), np.float32)
        self.rew = np.zeros((capacity, 1), np.float32)
        self.term = np.zeros((capacity, 1), np.float32)
        self.capacity, self.pos, self.full, self.rng = capacity, 0, False, rng

    def add(self, obs, next_obs, act, rew, terminated):
        i = self.pos
        self.obs[i], self.next_obs[i], self.act[i] = obs, next_obs, act
        self.rew[i], self.term[i] = rew, float(terminated)
        self.pos = (i + 1) % self.capacity
        self.full = self.full or self.pos == 0

    def sample(self, n):
        idx = self.rng.integers(0, self.capacity if self.full else self.pos, size=n)
        t = torch.from_numpy
        return (t(self.obs[idx]), t(self.act[idx]), t(self.rew[idx]),
                t(self.next_obs[idx]), t(self.term[idx]))


def polyak(target, source, tau):
    with torch.no_grad():
        for tp, sp in zip(target.parameters(), source.parameters()):
            tp.mul_(1.0 - tau).add_(sp, alpha=tau)


class Td3:
    def __init__(self, args, obs_dim, act_dim, low, high):
        h = args.hidden
        self.actor = Actor(obs_dim, act_dim, h, low, high)
        self.actor_t = Actor(obs_dim, act_dim, h, low, high)
        self.q1, self.q2 = Critic(obs_dim, act_dim, h), Critic(obs_dim, act_dim, h)
        self.q1_t, self.q2_t = Critic(obs_dim, act_dim, h), Critic(obs_dim, act_dim, h)
        for t, s in ((self.actor_t, self.actor), (self.q1_t, self.q1), (self.q2_t, self.q2)):
            t.load_state_dict(s.state_dict())
        self.q_opt = torch.optim.Adam(
            list(self.q1.parameters()) + list(self.q2.parameters()), lr=args.learning_rate)
        self.a_opt = torch.optim.Adam(self.actor.parameters(), lr=args.learning_rate)
        self.low = torch.tensor(low, dtype=torch.float32)
        self.high = torch.tensor(high, dtype=torch.float32)
        self.args, self.updates = args, 0

    def act(self, obs, rng):
        with torch.no_grad():
            a = self.actor(torch.from_numpy(obs.astype(np.float32))[None])[0].numpy()
        noise = rng.normal(0.0, 1.0, a.shape) * self.actor.scale.numpy() * self.args.exploration_noise
        return np.clip(a + noise, self.low.numpy(), self.high.numpy())

    def update(self, batch):
        a = self.args
        obs, act, rew, next_obs, term = batch
        with torch.no_grad():
            noise = (torch.randn_like(act) * a.policy_noise).clamp(-a.noise_clip, a.noise_clip)
            next_act = self.actor_t(next_obs) + noise * self.actor_t.scale
            next_act = torch.max(torch.min(next_act, self.high), self.low)
            q_next = torch.min(self.q1_t(next_obs, next_act), self.q2_t(next_obs, next_act))
            y = rew + (1.0 - term) * a.gamma * q_next
        q_loss = F.mse_loss(self.q1(obs, act), y) + F.mse_loss(self.q2(obs, act), y)
        self.q_opt.zero_grad()
        q_loss.backward()
        self.q_opt.step()
        self.updates += 1
        if self.updates % a.policy_delay == 0:
            actor_loss = -self.q1(obs, self.actor(obs)).mean()
            self.a_opt.zero_grad()
            actor_loss.backward()
            self.a_opt.step()
            for t, s in ((self.actor_t, self.actor), (self.q1_t, self.q1), (self.q2_t, self.q2)):
                polyak(t, s, a.tau)


def main():
    args = parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    env = gym.make(args.env_id)
    env.action_space.seed(args.seed)
    low, high = env.action_space.low.astype(np.float64), env.action_space.high.astype(np.float64)
    obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
    agent = Td3(args, obs_dim, act_dim, low, high)
    buf = Replay(args.buffer_size, obs_dim, act_dim, rng)
    split = {"env": 0.0, "inference": 0.0, "learn": 0.0}
    returns, ep_ret, ep_len = [], 0.0, 0
    start = time.perf_counter()
    t0 = time.perf_counter()
    obs, _ = env.reset(seed=args.seed)
    split["env"] += time.perf_counter() - t0
    for step in range(args.total_steps):
        t0 = time.perf_counter()
        if step < args.learning_starts:
            action = env.action_space.sample()
        else:
            action = agent.act(obs, rng)
        t1 = time.perf_counter()
        next_obs, reward, terminated, truncated, _ = env.step(action)
        ep_ret, ep_len = ep_ret + float(reward), ep_len + 1
        buf.add(obs, next_obs, action, reward, terminated)
        if terminated or truncated:
            returns.append(ep_ret)
            print(json.dumps({"episode": len(returns), "step": step + 1,
                              "return": ep_ret, "length": ep_len}), flush=True)
            ep_ret, ep_len = 0.0, 0
            next_obs, _ = env.reset()
        obs = next_obs
        t2 = time.perf_counter()
        if step >= args.learning_starts:
            agent.update(buf.sample(args.batch_size))
        t3 = time.perf_counter()
        split["inference"] += t1 - t0
        split["env"] += t2 - t1
        split["learn"] += t3 - t2
    seconds = time.perf_counter() - start
    last = returns[-args.window:]
    print(json.dumps({"summary": {
        "impl": "torch", "torch": torch.__version__, "threads": torch.get_num_threads(),
        "env_id": args.env_id, "seed": args.seed, "steps": args.total_steps,
        "updates": agent.updates, "episodes": len(returns),
        "final_return": sum(last) / max(len(last), 1), "window": len(last),
        "seconds": seconds, "env_steps_per_s": args.total_steps / seconds,
        "split": split,
    }}), flush=True)


if __name__ == "__main__":
    main()
