#!/usr/bin/env python3
"""The table of scripts/bench-td3: reads OUT/qsd-*/metrics.jsonl and
OUT/torch-*.jsonl, appends one JSON row per run to OUT/rows.jsonl and prints
a Markdown table (final return, env steps/s of the loop, time split) with
the speed ratios qsd / torch.
    bench_td3_table.py OUT N
"""

import glob
import json
import os
import re
import statistics
import sys


def qsd_row(run_dir):
    rounds = [json.loads(line) for line in open(os.path.join(run_dir, "metrics.jsonl"))]
    agents = len(rounds[-1]["R"])
    sec = {k: sum(r["seconds"][k] for r in rounds) for k in
           ("round", "env", "inference", "encoder", "learn")}
    steps = rounds[-1]["step"] * agents
    return {
        "impl": "qsd", "run": os.path.basename(run_dir), "agents": agents,
        "steps": steps, "final_return": statistics.mean(rounds[-1]["R"]),
        "seconds": sec["round"], "env_steps_per_s": steps / sec["round"],
        # The split is summed over agents (1 thread: the agents run in turn).
        "split": {"env": sec["env"] + sec["encoder"], "inference": sec["inference"],
                  "learn": sec["learn"]},
    }


def torch_row(path):
    lines = [json.loads(line) for line in open(path)]
    s = lines[-1]["summary"]
    return {"impl": "torch", "run": os.path.basename(path)[:-6], "agents": 1,
            "steps": s["steps"], "final_return": s["final_return"],
            "seconds": s["seconds"], "env_steps_per_s": s["env_steps_per_s"],
            "split": s["split"]}


def fmt(r):
    sp = r["split"]
    tot = sum(sp.values()) or 1.0
    return (f"| {r['run']} | {r['agents']} | {r['steps']} | {r['final_return']:.1f} | "
            f"{r['env_steps_per_s']:.2f} | " +
            " / ".join(f"{100 * sp[k] / tot:.0f}%" for k in ("env", "inference", "learn")) +
            f" | {1000 * sp['learn'] / max(r['updates'], 1):.1f} |")


def main():
    out, pop = sys.argv[1], int(sys.argv[2])
    ls_ = int(os.environ.get("LEARNING_STARTS", "1000"))
    rows = [qsd_row(d) for d in sorted(glob.glob(os.path.join(out, "qsd-*"))) if os.path.isdir(d)]
    # A torch run still going has no summary line yet: left out.
    rows += [torch_row(p) for p in sorted(glob.glob(os.path.join(out, "torch-*.jsonl")))
             if '"summary"' in open(p).read()]
    for r in rows:
        r["updates"] = max(r["steps"] - ls_ * r["agents"], 0)
    with open(os.path.join(out, "rows.jsonl"), "w") as f:
        for r in rows:
            f.write(json.dumps(r) + "\n")
    print("| run | agents | env steps | final return (last 20 ep.) | env steps/s | "
          "split env / inference / learn | learn ms per update |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(fmt(r))
    q1 = [r for r in rows if r["run"].startswith("qsd-n1-")]
    t1 = [r for r in rows if re.fullmatch(r"torch-s\d+", r["run"])]
    if q1 and t1:
        qs = statistics.mean(r["env_steps_per_s"] for r in q1)
        ts = statistics.mean(r["env_steps_per_s"] for r in t1)
        print(f"\none agent: qsd {qs:.2f} vs torch {ts:.2f} env steps/s: "
              f"qsd/torch = {qs / ts:.2f}x (target >= 1.5x)")
        print(f"final return: qsd {[round(r['final_return'], 1) for r in q1]} "
              f"torch {[round(r['final_return'], 1) for r in t1]}")
    qn = [r for r in rows if r["run"] == f"qsd-n{pop}-s0"]
    tn = [r for r in rows if r["run"].startswith(f"torch-seq{pop}-")]
    if qn and tn:
        t_total = sum(r["seconds"] for r in tn)
        t_rate = sum(r["steps"] for r in tn) / t_total
        q_rate = qn[0]["env_steps_per_s"]
        print(f"population of {pop}: qsd {q_rate:.2f} env steps/s (all agents) vs "
              f"{pop} torch agents in turn {t_rate:.2f}: qsd/torch = {q_rate / t_rate:.2f}x "
              f"(target >= 1.5x)")


if __name__ == "__main__":
    main()
