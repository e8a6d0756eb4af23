#!/usr/bin/env python3
"""docs/protocol.md's test on one setting's scores.

    scripts/protocol-test.py SCORES_JSON [--method qsd-pbt] [--returns RETURNS_MD]

SCORES_JSON is `qsd score RUN_DIR... --format json` over every run of the
setting (compare-methods.sh writes it as scores.json). For the method
(a row name: the method, or the run name without -sN under --group-by name)
against every other row, on the QSD score > 0 % and > 60 %: the means,
Welch's two-sided t-test, and a 95 % bootstrap interval of the difference of
means (10,000 resamples of seeds within each row, resampling seed 0). The
setting is a win when the method's mean is above every other row's on both
scores, each at p < 0.05 (the final-return rule is checked by
scripts/final-returns.sh's table, printed beside this one).
"""
import argparse
import json
import sys

import numpy as np
from scipy import stats


def per_run(scores):
    rows = {}
    for table in scores["tables"]:
        if table.get("bds"):
            continue
        for task in table["tasks"]:
            for m in task["methods"]:
                rows.setdefault(m["method"], {"all": [], "top": []})
            for r in task["runs"]:
                row = rows.setdefault(r["method"], {"all": [], "top": []})
                row["all"].append(r["qsd_score"])
                row["top"].append(r["qsd_score_above_60"])
    return rows


def bootstrap(a, b, rng, n=10_000):
    a, b = np.asarray(a), np.asarray(b)
    da = rng.choice(a, size=(n, len(a))).mean(axis=1)
    db = rng.choice(b, size=(n, len(b))).mean(axis=1)
    return np.percentile(da - db, [2.5, 97.5])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scores")
    ap.add_argument("--method", default="qsd-pbt")
    args = ap.parse_args()
    rows = per_run(json.load(open(args.scores)))
    if args.method not in rows:
        sys.exit(f"no row `{args.method}` in {args.scores}; rows: {', '.join(rows)}")
    me = rows[args.method]
    print(f"| vs | score | {args.method} | other | diff | Welch t | p | 95 % bootstrap of diff |")
    print("|---|---|---|---|---|---|---|---|")
    win = True
    for other, o in rows.items():
        if other == args.method:
            continue
        for key, label in (("all", "> 0 %"), ("top", "> 60 %")):
            a, b = me[key], o[key]
            t, p = stats.ttest_ind(a, b, equal_var=False)
            lo, hi = bootstrap(a, b, np.random.default_rng(0))
            diff = np.mean(a) - np.mean(b)
            ok = diff > 0 and p < 0.05
            win &= bool(ok)
            print(
                f"| {other} | {label} | {np.mean(a):.3f} ± {np.std(a, ddof=1):.3f} "
                f"| {np.mean(b):.3f} ± {np.std(b, ddof=1):.3f} | {diff:+.3f} | {t:.2f} "
                f"| {p:.3g} | [{lo:+.3f}, {hi:+.3f}] |"
            )
    print(f"\n{args.method}: {'win' if win else 'no win'} on the scores "
          f"(n = {len(me['all'])} runs; the return rule is in returns.md)")


if __name__ == "__main__":
    main()
