#!/usr/bin/env bash
# Issue 11/12's method table on a real task: mujoco/hopper (feature
# `mujoco`), TD3 with Q_B (eq. 8), bd_specs/hopper.bd, N = 4, each method on
# SEEDS seeds, scored together by `qsd score` (shared R_max) with final
# returns and one SVG (scripts/compare-methods.sh does the work).
#   scripts/compare-hopper.sh [STEPS_PER_AGENT=6000] [SEEDS=3] [OUT=runs/hopper] [JOBS=2]
# METHODS as for compare-methods.sh (default "qsd-pbt independent pbt"; add dvd).
# The settings below fit a 2-core machine (docs/reproduce.md has the measured
# steps/s and what they allow): Table 9's nets (256-256) and hyperparameters,
# but mini-batch 64 and one gradient step per 4 env steps, so an agent runs a
# few thousand env steps in minutes; PBT and the archive are scaled to the
# budget (exploit every quarter of it, 8 archive points), the λ schedule is
# Table 9's (t0 = 2e4, which exceeds a short budget: λ stays near λ0).
# EXTRA_SET appends more KEY=VALUE settings (e.g. "lambda.t0=1500").
set -euo pipefail
cd "$(dirname "$0")/.."
steps="${1:-6000}"
seeds="${2:-3}"
out="${3:-runs/hopper}"
jobs="${4:-2}"
SET="td3.batch_size=64 td3.gradient_steps=0.25 td3.learning_starts=$((steps / 6))
td3.buffer_size=$steps td3.round_steps=$((steps / 24)) pbt.interval=$((steps / 4))
archive.every=$((steps / 8)) archive.eval_episodes=2 ${EXTRA_SET:-}" \
CONFIG=examples/hopper_td3.yaml FEATURES=mujoco \
  exec scripts/compare-methods.sh "$steps" "$seeds" "$out" "$jobs"
