#!/usr/bin/env bash
# The paper's comparison at small scale: qsd-pbt, independent and pbt on the
# tunnel testbed (examples/testbed.yaml), SEEDS seeds each, trained here and
# scored by `qsd score` over the run directories: the Table-1 shape (mean ±
# std over seeds of the QSD score and its > 60 % variant, #step), one shared
# R_max, and one SVG with a curve and a ± std band per method.
#   scripts/compare-methods.sh [STEPS_PER_AGENT=60000] [SEEDS=5] [OUT=runs/compare] [JOBS=2]
# METHODS (default "qsd-pbt independent pbt") may add variants with one PPO
# setting changed, as METHOD+KEY=VALUE, e.g. "qsd-pbt+bootstrap_truncated=false";
# the rows are then named by run (`qsd score --group-by name`).
# QSD_BIN names a qsd binary to use instead of building the release one.
set -euo pipefail
cd "$(dirname "$0")/.."
steps="${1:-60000}"
seeds="${2:-5}"
out="${3:-runs/compare}"
jobs="${4:-2}"
if [ -n "${QSD_BIN:-}" ]; then
  bin="$QSD_BIN"
else
  cargo build --release --quiet
  bin="$PWD/target/release/qsd"
fi
mkdir -p "$out/configs"
methods="${METHODS:-qsd-pbt independent pbt}"
start=$(date +%s)
runs=()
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
    runs+=("$out/$name")
  done
done
ls "$out"/configs/*.yaml | xargs -P "$jobs" -I{} sh -c "nice '$bin' train {} --quiet > {}.log 2>&1 || { cat {}.log; exit 1; }"
echo "trained ${#runs[@]} runs of $steps steps/agent in $(( $(date +%s) - start ))s (jobs: $jobs)"
group=method
case "$methods" in *+*) group=name ;; esac
"$bin" score "${runs[@]}" --group-by "$group" --plot "$out/compare.svg" | tee "$out/table.md"
"$bin" score "${runs[@]}" --group-by "$group" --format json > "$out/scores.json"
echo "table: $out/table.md; plot: $out/compare.svg; scores: $out/scores.json"
