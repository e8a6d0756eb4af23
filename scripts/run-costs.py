#!/usr/bin/env python3
"""What each method of a comparison spent: per method (mean ± sample std over
its runs) the env steps of the whole population, training and evaluation
apart, the wall time, and env steps per second against `independent`'s,
read from each run's `qsd train` summary line (`OUT/configs/NAME.yaml.log`,
as scripts/compare-methods.sh writes it).

    scripts/run-costs.py OUT
"""
import re
import statistics
import sys
from pathlib import Path

SUMMARY = re.compile(
    r": (?P<method>[a-z0-9-]+) \((?P<agents>\d+) agents\), (?P<steps>\d+) steps/agent"
    r".* in (?P<updates>\d+) updates, (?P<secs>[0-9.]+)s, [0-9.]+ env steps/s"
    r"(?: \(with (?P<eval>\d+) evaluation env steps\))?"
)


def runs(out):
    """(method, training env steps, evaluation env steps, seconds) per run log."""
    for log in sorted((out / "configs").glob("*.yaml.log")):
        for line in log.read_text().splitlines():
            m = SUMMARY.search(line)
            if m:
                train = int(m["agents"]) * int(m["steps"])
                yield m["method"], train, int(m["eval"] or 0), float(m["secs"])
                break
        else:
            print(f"{log}: no summary line (the run failed?)", file=sys.stderr)


def stat(values, fmt="{:.0f}"):
    sd = statistics.stdev(values) if len(values) > 1 else 0.0
    return f"{fmt.format(statistics.mean(values))} ± {fmt.format(sd)}"


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    by_method = {}
    for method, train, evals, secs in runs(Path(sys.argv[1])):
        by_method.setdefault(method, []).append((train, evals, secs))
    if not by_method:
        sys.exit(f"{sys.argv[1]}/configs: no run logs with a summary line")
    rate = {m: statistics.mean((t + e) / s for t, e, s in r) for m, r in by_method.items()}
    base = rate.get("independent")
    print("| method | runs | training env steps | evaluation env steps (counted) | wall s | env steps/s | vs independent |")
    print("|---|---|---|---|---|---|---|")
    for method, r in by_method.items():
        train, evals, secs = zip(*r)
        ratio = f"{rate[method] / base:.2f}×" if base else "n/a"
        print(
            f"| {method} | {len(r)} | {stat(train)} | {stat(evals)} | {stat(secs, '{:.1f}')} "
            f"| {rate[method]:.0f} | {ratio} |"
        )


if __name__ == "__main__":
    main()
