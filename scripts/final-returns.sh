#!/usr/bin/env bash
# Final returns of training runs, per run and per method (or variant) (mean ± sample std
# over seeds): the population's running training return at the last
# `metrics.jsonl` line (mean and best agent) and the evaluated quality of the
# last archive point (`archive.jsonl`, mean and best agent), so a QSD table
# can be read beside the quality each method reached.
#   scripts/final-returns.sh RUN_DIR...
set -euo pipefail
exec python3 - "$@" <<'EOF'
import json, re, statistics, sys
from pathlib import Path

def jsonl(path):
    if not path.is_file():
        print(f"{path}: missing; its columns are n/a", file=sys.stderr)
        return []
    out = []
    for line in path.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            pass  # a torn last line of a killed run
    return out

def method_of(run):
    for line in (run / "config.yaml").read_text().splitlines():
        if line.startswith("method:"):
            return line.split(":", 1)[1].split("#")[0].strip()
    return "?"

def stat(v):
    if not v:
        return "n/a"
    sd = statistics.stdev(v) if len(v) > 1 else 0.0
    return f"{statistics.mean(v):.1f} ± {sd:.1f}"

rows, by_method = [], {}
for arg in sys.argv[1:]:
    run = Path(arg)
    if not (run / "config.yaml").is_file():
        sys.exit(f"{run}: not a run directory (no config.yaml); pass run directories")
    metrics = [m for m in jsonl(run / "metrics.jsonl") if "R" in m]
    archive = [r for r in jsonl(run / "archive.jsonl") if "quality" in r]
    last = metrics[-1] if metrics else None
    step = max((r["step"] for r in archive), default=None)
    q = [r["quality"] for r in archive if r["step"] == step]
    row = {
        "run": run.name, "method": method_of(run),
        "step": last["step"] if last else None,
        "R_mean": statistics.mean(last["R"]) if last else None,
        "R_best": max(last["R"]) if last else None,
        "archive_step": step,
        "q_mean": statistics.mean(q) if q else None,
        "q_best": max(q) if q else None,
    }
    rows.append(row)
    # Rows by run name less its seed suffix (`compare-methods.sh` names
    # runs TAG-sSEED, so variants of one method stay apart), else by method.
    m = re.fullmatch(r"(.+)-s\d+", run.name)
    by_method.setdefault(m.group(1) if m else row["method"], []).append(row)

f = lambda x: "n/a" if x is None else f"{x:.1f}"
print("| run | method | step | running R mean | running R best | archive step | eval quality mean | eval quality best |")
print("|---|---|---|---|---|---|---|---|")
for r in rows:
    print(f"| {r['run']} | {r['method']} | {r['step']} | {f(r['R_mean'])} | {f(r['R_best'])} "
          f"| {r['archive_step']} | {f(r['q_mean'])} | {f(r['q_best'])} |")
print()
print("| method | runs | running R mean | running R best | eval quality mean | eval quality best |")
print("|---|---|---|---|---|---|")
for m, rs in by_method.items():
    col = lambda k: stat([r[k] for r in rs if r[k] is not None])
    print(f"| {m} | {len(rs)} | {col('R_mean')} | {col('R_best')} | {col('q_mean')} | {col('q_best')} |")
EOF
