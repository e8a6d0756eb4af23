#!/usr/bin/env bash
# The paper's comparison at small scale: each method, SEEDS seeds, trained
# here from one base config and scored by `qsd score` over the run
# directories: the Table-1 shape (mean ± std over seeds of the QSD score and
# its > 60 % variant, #step), one shared R_max, one SVG with a curve and a
# ± std band per method, and each run's final returns.
#   scripts/compare-methods.sh [STEPS_PER_AGENT=60000] [SEEDS=5] [OUT=runs/compare] [JOBS=2]
# Environment:
#   CONFIG    base config (default examples/testbed.yaml; e.g.
#             examples/hopper_td3.yaml with FEATURES=mujoco, examples/boxing.yaml
#             with FEATURES=atari)
#   METHODS   default "qsd-pbt independent pbt"; add dvd where it exists. A
#             variant with one setting changed is METHOD+KEY=VALUE, e.g.
#             "qsd-pbt+bootstrap_truncated=false" (KEY in the backbone's section,
#             ppo: or td3:) or "qsd-pbt+lambda.t0=5000" (SECTION.KEY); several
#             settings are joined by +, "qsd-pbt+lambda.lambda0=1+lambda.t0=5000"; the
#             rows are then named by run (`qsd score --group-by name`).
#   SET       settings for every run, "KEY=VALUE ..." with KEY a top-level key
#             (population=4) or SECTION.KEY (td3.learning_starts=1000).
#   FEATURES  cargo features of the release build (e.g. mujoco).
#   QSD_BIN   a qsd binary to use instead of building the release one.
#   SCORE_ARGS extra `qsd score` arguments (e.g. "--task-rmax atari/boxing=100").
#   SEED0     the first seed (default 0): seeds SEED0 … SEED0+SEEDS−1
#             (docs/protocol.md: tuning seeds 100–102, final seeds 0–4).
#   SCORE_ALL=1 scores every run directory in OUT, not only this call's (a
#             method trained later beside earlier runs of the same budget).
# Runs are niced (nice -n 5) and use `threads: 1` each, JOBS at a time.
set -euo pipefail
cd "$(dirname "$0")/.."
steps="${1:-60000}"
seeds="${2:-5}"
out="${3:-runs/compare}"
jobs="${4:-2}"
config="${CONFIG:-examples/testbed.yaml}"
if [ -n "${QSD_BIN:-}" ]; then
  bin="$QSD_BIN"
else
  cargo build --release --quiet ${FEATURES:+--features "$FEATURES"}
  bin="$PWD/target/release/qsd"
fi
backbone=$(sed -n 's/^backbone: *\([a-z0-9]*\).*/\1/p' "$config")
backbone="${backbone:-ppo}"

# set_key FILE KEY VALUE: KEY is top-level or SECTION.KEY; an absent key is
# added (an absent section too), a present one replaced (archive.every and
# archive.points replace each other).
set_key() {
  local file="$1" key="$2" value="$3"
  if [ "${key#*.}" = "$key" ]; then
    if grep -q "^$key:" "$file"; then
      sed -i "s#^$key:.*#$key: $value#" "$file"
    else
      printf '%s: %s\n' "$key" "$value" >> "$file"
    fi
    return
  fi
  local section="${key%%.*}" sub="${key#*.}"
  # archive.every and archive.points both set the cadence: one replaces the other.
  case "$key" in
    archive.every) sed -i '/^archive:/,/^[^ #]/ {/^  points:/d}' "$file" ;;
    archive.points) sed -i '/^archive:/,/^[^ #]/ {/^  every:/d}' "$file" ;;
  esac
  if ! grep -q "^$section:" "$file"; then
    printf '%s:\n  %s: %s\n' "$section" "$sub" "$value" >> "$file"
  elif sed -n "/^$section:/,/^[^ #]/p" "$file" | grep -q "^  $sub:"; then
    sed -i "/^$section:/,/^[^ #]/ s#^  $sub:.*#  $sub: $value#" "$file"
  else
    sed -i "/^$section:/a\\  $sub: $value" "$file"
  fi
}

mkdir -p "$out/configs"
methods="${METHODS:-qsd-pbt independent pbt}"
start=$(date +%s)
runs=()
cfgs=()
for variant in $methods; do
  method="${variant%%+*}"
  tag=$(printf '%s' "$variant" | tr '+=.' '---')
  for seed in $(seq "${SEED0:-0}" $((${SEED0:-0} + seeds - 1))); do
    name="$tag-s$seed"
    cfg="$out/configs/$name.yaml"
    sed -e "s#^bd: \.\./#bd: $PWD/#" "$config" > "$cfg"
    set_key "$cfg" method "$method"
    set_key "$cfg" seed "$seed"
    set_key "$cfg" total_steps "$steps"
    set_key "$cfg" threads 1
    for kv in ${SET:-}; do set_key "$cfg" "${kv%%=*}" "${kv#*=}"; done
    if [ "$variant" != "$method" ]; then
      IFS='+' read -r -a kvs <<< "${variant#*+}"
      for kv in "${kvs[@]}"; do
        k="${kv%%=*}"
        case "$k" in *.*) ;; *) k="$backbone.$k" ;; esac
        set_key "$cfg" "$k" "${kv#*=}"
      done
    fi
    set_key "$cfg" out_dir "$out"
    set_key "$cfg" name "$name"
    rm -rf "${out:?}/$name"
    runs+=("$out/$name")
    cfgs+=("$cfg")
  done
done
# Only this call's configs: OUT may hold other calls' runs (e.g. a method
# added later), which are kept and not retrained.
printf '%s\n' "${cfgs[@]}" | xargs -P "$jobs" -I{} sh -c "nice -n 5 '$bin' train {} --quiet > {}.log 2>&1 || { cat {}.log; exit 1; }"
echo "trained ${#runs[@]} runs of $steps steps/agent in $(( $(date +%s) - start ))s (jobs: $jobs)"
if [ -n "${SCORE_ALL:-}" ]; then
  runs=()
  for d in "$out"/*/; do [ -f "$d/config.yaml" ] && runs+=("${d%/}"); done
fi
group=method
case "$methods" in *+*) group=name ;; esac
# shellcheck disable=SC2086
"$bin" score "${runs[@]}" --group-by "$group" ${SCORE_ARGS:-} --plot "$out/compare.svg" | tee "$out/table.md"
# shellcheck disable=SC2086
"$bin" score "${runs[@]}" --group-by "$group" ${SCORE_ARGS:-} --format json > "$out/scores.json"
scripts/final-returns.sh "${runs[@]}" | tee "$out/returns.md"
echo "table: $out/table.md; returns: $out/returns.md; plot: $out/compare.svg; scores: $out/scores.json"
