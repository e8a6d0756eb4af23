#!/usr/bin/env bash
# Makes the reference runs of tests/train_reference.rs: trains each config
# with the code as checked out and copies its archive.jsonl and its
# metrics.jsonl (without the wall-clock fields) to tests/data/ref_NAME/.
# Run it from the commit that added the references (see that test's docs),
# never to "fix" a failing comparison with the code under test.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --bin qsd
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
# NAMES (default: all) picks some of them, e.g. `scripts/make-reference-runs.sh dvd td3`;
# the `mpi` reference runs on 2 ranks (`--features mpi`, OpenMPI from setup.sh).
all="testbed:examples/testbed.yaml pbt:tests/data/ref_pbt.yaml torque:tests/data/ref_torque.yaml dvd:tests/data/ref_dvd.yaml td3:tests/data/ref_td3.yaml mpi:tests/data/ref_mpi.yaml"
pairs=""
for pair in $all; do
  if [ $# -eq 0 ] || [[ " $* " == *" ${pair%%:*} "* ]]; then pairs="$pairs $pair"; fi
done
for pair in $pairs; do
  name=${pair%%:*}
  cfg=${pair#*:}
  # The run directory name and place do not enter the archive; keep the
  # config's own relative `bd:` path working by training from its directory.
  dir=$(dirname "$cfg")
  tmpcfg="$dir/.ref-$name.yaml"
  { cat "$cfg"; printf '\nout_dir: %s\nname: %s\n' "$out" "$name"; } >"$tmpcfg"
  start=$(date +%s%N)
  if [ "$name" = mpi ]; then
    # Last in the list, so the binary with the feature serves only this run.
    cargo build --bin qsd --features mpi
    OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 \
      mpirun --oversubscribe -n 2 ./target/debug/qsd train "$tmpcfg" --quiet
  else
    ./target/debug/qsd train "$tmpcfg"
  fi
  end=$(date +%s%N)
  rm -f "$tmpcfg"
  echo "$name: $(( (end - start) / 1000000 )) ms (debug build)"
  mkdir -p "tests/data/ref_$name"
  cp "$out/$name/archive.jsonl" "tests/data/ref_$name/archive.jsonl"
  python3 - "$out/$name/metrics.jsonl" "tests/data/ref_$name/metrics.jsonl" <<'PY'
import json, sys
src, dst = sys.argv[1], sys.argv[2]
with open(src) as f, open(dst, "w") as g:
    for line in f:
        if line.strip():
            v = json.loads(line)
            v.pop("seconds", None)
            v.pop("env_steps_per_s", None)
            v.pop("comm", None)
            g.write(json.dumps(v) + "\n")
PY
done
