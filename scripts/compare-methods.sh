#!/usr/bin/env bash
# The paper's comparison at small scale: qsd-pbt, independent and pbt on the
# tunnel testbed (examples/testbed.yaml), SEEDS seeds each, scored together
# by `qsd score` (shared quality range), with mean ± std of the QSD score and
# of its > 60 % variant, and one SVG with the three mean curves.
#   scripts/compare-methods.sh [STEPS_PER_AGENT=60000] [SEEDS=5] [OUT=runs/compare] [JOBS=2]
# METHODS (default "qsd-pbt independent pbt") may add variants with one PPO
# setting changed, as METHOD+KEY=VALUE, e.g. "qsd-pbt+bootstrap_truncated=false".
set -euo pipefail
cd "$(dirname "$0")/.."
steps="${1:-60000}"
seeds="${2:-5}"
out="${3:-runs/compare}"
jobs="${4:-2}"
cargo build --release --quiet
bin="$PWD/target/release/qsd"
mkdir -p "$out/configs"
methods="${METHODS:-qsd-pbt independent pbt}"
start=$(date +%s)
for variant in $methods; do
  method="${variant%%+*}"
  ppo_line=""
  if [ "$variant" != "$method" ]; then
    kv="${variant#*+}"
    ppo_line="  ${kv%%=*}: ${kv#*=}"
  fi
  tag=$(printf '%s' "$variant" | tr '+=' '--')
  for seed in $(seq 0 $((seeds - 1))); do
    name="$tag-s$seed"
    sed -e "s/^method:.*/method: $method/" -e "s/^seed:.*/seed: $seed/" \
        -e "s/^total_steps:.*/total_steps: $steps/" -e "s/^threads:.*/threads: 1/" \
        -e "s#^bd: ../#bd: $PWD/#" examples/testbed.yaml > "$out/configs/$name.yaml"
    if [ -n "$ppo_line" ]; then
      sed -i "/^ppo:/a\\$ppo_line" "$out/configs/$name.yaml"
    fi
    printf 'out_dir: %s\nname: %s\n' "$out" "$name" >> "$out/configs/$name.yaml"
    rm -rf "${out:?}/$name"
  done
done
ls "$out"/configs/*.yaml | xargs -P "$jobs" -I{} sh -c "nice '$bin' train {} --quiet > {}.log 2>&1 || { cat {}.log; exit 1; }"
tags=$(for v in $methods; do printf '%s ' "$v" | tr '+=' '--'; done)
echo "trained $(( $(echo $tags | wc -w) * seeds)) runs of $steps steps/agent in $(( $(date +%s) - start ))s (jobs: $jobs)"
archives=$(for m in $tags; do for s in $(seq 0 $((seeds - 1))); do echo "$out/$m-s$s/archive.jsonl"; done; done)
# shellcheck disable=SC2086
"$bin" score $archives --diversity "$out/configs/$(echo $tags | cut -d" " -f1)-s0.yaml" --format json > "$out/scores.json"
# shellcheck disable=SC2086
python3 - "$out" "$seeds" "$steps" $tags <<'PY'
import json, statistics, sys
out, seeds, steps, tags = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4:]
scores = json.load(open(f"{out}/scores.json"))
by = {}
for s in scores:
    m = s["archive"].split("/")[-2].rsplit("-s", 1)[0]
    by.setdefault(m, []).append(s)
def ms(v):
    return f"{statistics.mean(v):.3f} ± {statistics.stdev(v) if len(v) > 1 else 0.0:.3f}"
lines = [f"{seeds} seeds, {steps} env steps/agent, N = 5, tunnel testbed:", "",
         "| method | QSD score | score > 60 % | final running R (population mean) |", "|---|---|---|---|"]
def final_r(m, s):
    last = open(f"{out}/{m}-s{s}/metrics.jsonl").read().strip().splitlines()[-1]
    r = json.loads(last)["R"]
    return sum(r) / len(r)
for m in tags:
    v = by[m]
    fr = [final_r(m, s) for s in range(seeds)]
    lines.append(f"| {m} | {ms([x['qsd_score'] for x in v])} | {ms([x['qsd_score_above_60'] for x in v])} | {ms(fr)} |")
table = "\n".join(lines)
print(table)
open(f"{out}/table.md", "w").write(table + "\n")
# One SVG: mean Div per quality interval, one curve per method.
colors = {"qsd-pbt": "#d62728", "independent": "#1f77b4", "pbt": "#2ca02c"}
W, H, L, B = 720, 420, 60, 50
iv = scores[0]["intervals"]
xmax = iv[-1]["hi"]
curves = {m: [statistics.mean(a["intervals"][k]["div"] for a in v) for k in range(len(iv))] for m, v in by.items()}
ymax = max(max(c) for c in curves.values()) or 1.0
px = lambda x: L + (W - L - 20) * x / xmax
py = lambda y: H - B - (H - B - 20) * y / ymax
svg = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="sans-serif" font-size="12">',
       f'<rect width="{W}" height="{H}" fill="white"/>',
       f'<line x1="{L}" y1="{H-B}" x2="{W-20}" y2="{H-B}" stroke="black"/>',
       f'<line x1="{L}" y1="{H-B}" x2="{L}" y2="20" stroke="black"/>',
       f'<text x="{W/2}" y="{H-10}" text-anchor="middle">quality (interval midpoint; tunnel return)</text>',
       f'<text x="15" y="{H/2}" transform="rotate(-90 15 {H/2})" text-anchor="middle">Div per interval (mean over {seeds} seeds)</text>']
for k in range(5):
    y = ymax * k / 4
    svg.append(f'<text x="{L-5}" y="{py(y)+4}" text-anchor="end">{y:.2f}</text>')
for k in range(len(iv) + 1):
    x = xmax * k / len(iv)
    svg.append(f'<text x="{px(x)}" y="{H-B+15}" text-anchor="middle">{x:.0f}</text>')
for i, (m, c) in enumerate(curves.items()):
    pts = " ".join(f"{px((a['lo']+a['hi'])/2):.1f},{py(y):.1f}" for a, y in zip(iv, c))
    svg.append(f'<polyline fill="none" stroke="{colors.get(m, "black")}" stroke-width="2" points="{pts}"/>')
    svg.append(f'<text x="{L+10}" y="{30+15*i}" fill="{colors.get(m, "black")}">{m}</text>')
svg.append("</svg>")
open(f"{out}/compare.svg", "w").write("\n".join(svg) + "\n")
print(f"plot: {out}/compare.svg; scores: {out}/scores.json")
PY
