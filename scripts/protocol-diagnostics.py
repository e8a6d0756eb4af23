#!/usr/bin/env python3
"""docs/protocol.md's diagnostics of training runs, from their run directories.

    scripts/protocol-diagnostics.py RUN_DIR...

Per run (a row each), read from metrics.jsonl and archive.jsonl:
- lambda: λ_j averaged over agents, at the first signal round, mid-run and the end;
- share: the diversity term's share of the policy advantage (PPO's
  `div_share` loss; mean over agents and rounds that carried a push);
- R2: V_B's R² against the exact BDs of the rollout's finished episodes
  (`bd_r2[i]`), per BD entry, averaged over agents over the second half
  of the run;
- lag: how far the monitor's running BDs B̂_j (last `monitor.window`
  episodes) are from the exact BDs of the archive evaluation at the same
  step, mean |B̂ − B| per BD entry over agents and archive points;
- div: the population's Div at the monitor's BDs at 25/50/75/100 % of the run.
"""
import json
import sys
from pathlib import Path


def lines(path):
    out = []
    for raw in open(path):
        try:
            out.append(json.loads(raw))
        except json.JSONDecodeError:
            pass  # a torn last line
    return out


def mean(xs):
    xs = [x for x in xs if x is not None]
    return sum(xs) / len(xs) if xs else None


def fmt(x, nd=3):
    return "—" if x is None else f"{x:.{nd}f}"


def diagnose(run):
    metrics = lines(run / "metrics.jsonl")
    archive = lines(run / "archive.jsonl")
    names = archive[0]["bd_names"]
    records = archive[1:]
    lam = [mean(m["lambda"]) for m in metrics if m.get("div") is not None]
    share = mean(
        [a.get("div_share") for m in metrics for a in (m.get("losses") or [])]
    )
    half = metrics[len(metrics) // 2 :]
    r2 = [
        mean([a.get(f"bd_r2[{i}]") for m in half for a in (m.get("losses") or [])])
        for i in range(len(names))
    ]
    by_step = {m["step"]: m for m in metrics}
    lags = [[] for _ in names]
    for r in records:
        m = by_step.get(r["step"])
        if m is None:
            continue
        mon = m["bd"][r["agent"]]
        for i, (a, b) in enumerate(zip(mon, r["bd"])):
            lags[i].append(abs(a - b))
    divs = [m.get("div") for m in metrics]
    at = [divs[max(0, round(f * len(divs)) - 1)] for f in (0.25, 0.5, 0.75, 1.0)]
    return {
        "lambda": [lam[0], lam[len(lam) // 2], lam[-1]] if lam else [None] * 3,
        "share": share,
        "r2": r2,
        "lag": [mean(x) for x in lags],
        "div": at,
        "names": names,
    }


def main():
    runs = [Path(p) for p in sys.argv[1:]]
    if not runs:
        sys.exit(__doc__)
    names = None
    for run in runs:
        d = diagnose(run)
        if names is None:
            names = d["names"]
            print(
                "| run | λ first/mid/end | share | R² per BD ("
                + ", ".join(names)
                + ") | lag per BD | Div at 25/50/75/100 % |"
            )
            print("|---|---|---|---|---|---|")
        print(
            f"| {run.name} | {' / '.join(fmt(x) for x in d['lambda'])} | {fmt(d['share'], 2)} "
            f"| {', '.join(fmt(x, 2) for x in d['r2'])} | {', '.join(fmt(x) for x in d['lag'])} "
            f"| {' / '.join(fmt(x) for x in d['div'])} |"
        )


if __name__ == "__main__":
    main()
