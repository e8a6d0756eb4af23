"""CleanRL-style PPO in NumPy (linear softmax policy, linear value) on
Gymnasium CartPole, logging each finished episode's BD vector from
info["bd"] (qsd.gym.BDVectorWrapper over a vector env).

No torch: the policy is linear, so the clipped-surrogate, value and entropy
gradients have short closed forms, and Adam is a few lines.

    .venv/bin/python examples/python/ppo_bd_logging.py --updates 60
"""

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np

import qsd
from qsd.gym import BDVectorWrapper

ROOT = Path(__file__).resolve().parents[2]


class Adam:
    def __init__(self, params, lr):
        self.lr, self.t = lr, 0
        self.m = [np.zeros_like(p) for p in params]
        self.v = [np.zeros_like(p) for p in params]

    def step(self, params, grads, b1=0.9, b2=0.999, eps=1e-8):
        self.t += 1
        for p, g, m, v in zip(params, grads, self.m, self.v):
            m[:] = b1 * m + (1 - b1) * g
            v[:] = b2 * v + (1 - b2) * g * g
            p -= self.lr * (m / (1 - b1**self.t)) / (np.sqrt(v / (1 - b2**self.t)) + eps)


def softmax(z):
    z = z - z.max(axis=-1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=-1, keepdims=True)


def features(obs):
    return np.concatenate([obs, np.ones((len(obs), 1))], axis=1)  # bias column


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--spec", default=str(ROOT / "bd_specs" / "cartpole.bd"))
    ap.add_argument("--envs", type=int, default=4)
    ap.add_argument("--steps", type=int, default=128)
    ap.add_argument("--updates", type=int, default=60)
    ap.add_argument("--epochs", type=int, default=4)
    ap.add_argument("--minibatches", type=int, default=4)
    ap.add_argument("--lr", type=float, default=0.01)
    ap.add_argument("--gamma", type=float, default=0.99)
    ap.add_argument("--lam", type=float, default=0.95)
    ap.add_argument("--clip", type=float, default=0.2)
    ap.add_argument("--ent", type=float, default=0.01)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    spec = qsd.check(args.spec, schema="cartpole")
    env = BDVectorWrapper(gym.make_vec("CartPole-v1", num_envs=args.envs, vectorization_mode="sync"), spec)
    rng = np.random.default_rng(args.seed)
    wp, wv = np.zeros((5, 2)), np.zeros(5)
    opt = Adam([wp, wv], args.lr)
    n, T = args.envs, args.steps
    obs, _ = env.reset(seed=args.seed)
    resetting = np.zeros(n, bool)  # NEXT_STEP autoreset: the step after an end is a reset
    ep_ret, episodes = np.zeros(n), 0
    print("episode  return  " + "  ".join(f"{c:>11}" for c in spec.columns))
    for update in range(args.updates):
        X = np.zeros((T, n, 5)); A = np.zeros((T, n), int); LP = np.zeros((T, n))
        R = np.zeros((T, n)); D = np.zeros((T, n)); V = np.zeros((T + 1, n)); M = np.zeros((T, n))
        for t in range(T):
            x = features(obs)
            p = softmax(x @ wp)
            a = (rng.random(n) < p[:, 1]).astype(int)
            X[t], A[t], LP[t], V[t] = x, a, np.log(p[np.arange(n), a]), x @ wv
            M[t] = ~resetting
            obs, r, term, trunc, info = env.step(a)
            R[t], D[t] = r, term
            ep_ret += r * M[t]
            done = (term | trunc) & ~resetting
            for i in np.flatnonzero(done):
                episodes += 1
                bd = info["bd"][i]  # the spec's BDs of the episode that just ended
                if episodes % 10 == 0:
                    print(f"{episodes:7d}  {ep_ret[i]:6.0f}  " + "  ".join(f"{b:11.4f}" for b in bd))
                ep_ret[i] = 0
            # A truncated episode's last value is bootstrapped, a terminated one's is 0.
            D[t] = np.where(trunc & ~term, 0.0, D[t])
            resetting = done
        V[T] = features(obs) @ wv
        adv = np.zeros((T, n)); last = np.zeros(n)
        for t in reversed(range(T)):
            nonterminal = 1.0 - D[t]
            delta = R[t] + args.gamma * V[t + 1] * nonterminal - V[t]
            last = delta + args.gamma * args.lam * nonterminal * last
            last = np.where(M[t] > 0, last, 0.0)  # reset steps carry no transition
            adv[t] = last
        ret = adv + V[:T]
        keep = M.reshape(-1) > 0
        bx, ba, blp = X.reshape(-1, 5)[keep], A.reshape(-1)[keep], LP.reshape(-1)[keep]
        badv, bret = adv.reshape(-1)[keep], ret.reshape(-1)[keep]
        for _ in range(args.epochs):
            order = rng.permutation(len(bx))
            for mb in np.array_split(order, args.minibatches):
                x, a, lp_old, ret_mb = bx[mb], ba[mb], blp[mb], bret[mb]
                ad = badv[mb]
                ad = (ad - ad.mean()) / (ad.std() + 1e-8)
                p = softmax(x @ wp)
                lp = np.log(p[np.arange(len(a)), a])
                ratio = np.exp(lp - lp_old)
                # d(-min(r A, clip(r) A))/d logp: -r A where the unclipped term is the min.
                active = ((ad > 0) & (ratio < 1 + args.clip)) | ((ad < 0) & (ratio > 1 - args.clip))
                g_lp = -np.where(active, ratio * ad, 0.0) / len(a)
                onehot = np.eye(2)[a]
                g_logits = g_lp[:, None] * (onehot - p)
                ent = -(p * np.log(p)).sum(axis=1)
                g_logits -= args.ent * (-p * (np.log(p) + ent[:, None])) / len(a)
                v = x @ wv
                g_v = (v - ret_mb) / len(a)
                opt.step([wp, wv], [x.T @ g_logits, x.T @ g_v])
    print(f"{episodes} episodes; last policy weights:\n{wp}")


if __name__ == "__main__":
    main()
