#!/usr/bin/env bash
# The paper's Table 1 on Hopper with all six columns: qsd-pbt, dvd, pbt and
# independent (TD3, compare-hopper.sh's settings: the TD3 example's N = 4
# agents × STEPS) beside qd-pg and edo-cs from their own examples
# (examples/hopper_qd_pg.yaml, examples/hopper_edo_cs.yaml), every method
# given the same env steps per seed: 4 × STEPS in all. An archive method learns from its evaluation
# episodes, so they count (`qd.count_evaluation`), and its budget per agent
# is 4 × STEPS / its population; a learner's archive evaluations are
# measurement only and do not. Every run is scored together (one R_max),
# with final returns and each method's env steps and wall time
# (scripts/run-costs.py).
#   scripts/compare-table1.sh [STEPS_PER_AGENT=20000] [SEEDS=3] [OUT=runs/table1] [JOBS=2]
# Environment:
#   LEARNERS  the learners to train (default "qsd-pbt dvd pbt independent");
#             empty keeps the learner runs already in OUT (e.g. a protocol
#             setting's, linked in) and trains only the archive methods.
#   ARCHIVE   the archive methods (default "qd-pg edo-cs").
#   SEED0, QSD_BIN, JOBS as for compare-methods.sh.
set -euo pipefail
cd "$(dirname "$0")/.."
steps="${1:-20000}"
seeds="${2:-3}"
out="${3:-runs/table1}"
jobs="${4:-2}"
learners="${LEARNERS-qsd-pbt dvd pbt independent}"
if [ -n "$learners" ]; then
  METHODS="$learners" scripts/compare-hopper.sh "$steps" "$seeds" "$out" "$jobs"
fi
# population: N of a config file.
population_of() { sed -n 's/^population: *\([0-9]*\).*/\1/p' "$1"; }
# The learners' population (compare-hopper.sh keeps the TD3 example's).
learner_agents=$(population_of examples/hopper_td3.yaml)
for method in ${ARCHIVE:-qd-pg edo-cs}; do
  config="examples/hopper_${method/-/_}.yaml"
  per_agent=$((learner_agents * steps / $(population_of "$config")))
  METHODS="$method" CONFIG="$config" FEATURES=mujoco SCORE_ALL=1 \
    SET="qd.count_evaluation=true ${ARCHIVE_SET:-}" \
    scripts/compare-methods.sh "$per_agent" "$seeds" "$out" "$jobs"
done
python3 scripts/run-costs.py "$out" | tee "$out/costs.md"
