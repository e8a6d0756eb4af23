#!/usr/bin/env bash
# The project's test command (README "Set up"). scripts/setup.sh installs
# what the optional features' tests need (libmujoco, Gymnasium assets, the
# ALE sources and ROMs, a Python venv for reference traces); the default
# build needs no native library.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
cargo test --all-targets "$@"
cargo test --doc
# The Python package (python/): build it into .venv with maturin (dev
# profile, sharing target/ with the builds above) and run its pytest suite
# against the CLI those builds made.
scripts/test-python.sh
# MuJoCo parity against Gymnasium (feature `mujoco`, linked to the libmujoco setup.sh fetched),
# and the tests that train or resume on MuJoCo tasks (the archive methods' examples,
# TD3 on Hopper, the envs' saved states and CLI).
cargo test --features mujoco --test mujoco --test train_qd --test train_resume --test env_state \
  --test cli_env --lib "$@"
# Atari parity against ale-py 0.12.1 (feature `atari`: build.rs compiles ALE
# 0.12.1 from the sources setup.sh extracted; the first build takes minutes).
# tests/replay.rs holds the Atari replay test (`atari_recordings_replay_as_recorded`).
cargo test --features atari --test atari --test replay --lib "$@"
# A population across MPI ranks (feature `mpi`, OpenMPI from setup.sh): the
# tests start `mpirun --oversubscribe -n 2` and `-n 4` themselves (as root
# through OpenMPI's OMPI_ALLOW_RUN_AS_ROOT switches).
cargo test --features mpi --test mpi "$@"
