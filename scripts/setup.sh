#!/usr/bin/env bash
# Installs what the optional features need into ignored folders; idempotent.
#   .venv/                  Python with numpy, gymnasium 1.4.0, mujoco 3.17.0,
#                           maturin, pytest and pyribs (the python/ package)
#                           (reference traces for the parity tests, NumPy fixtures)
#   .deps/mujoco/lib/       libmujoco.so.3.17.0 from PyPI's mujoco wheel, plus the
#                           `libmujoco.so` link mujoco-rs's build script wants
#   .deps/mujoco/assets/    Gymnasium's MJCF files (hopper.xml, walker2d_v5.xml, humanoid.xml)
#   .venv/ also gets ale-py 0.12.1 and OpenCV (Atari reference traces with
#                           INTER_AREA resizing, bench baseline)
#   .deps/atari/ale-src/ale/  ALE 0.12.1's C++ sources from the ale-py 0.12.1 sdist,
#                           compiled by build.rs with the `atari` feature (no CMake)
#   .deps/atari/roms/       the five games' ROMs from the ale-py wheel (ale_py/roms/*.bin)
#   system packages         OpenMPI (mpirun, libmpi, mpicc) and libclang for the `mpi`
#                           feature (rsmpi's build runs bindgen on mpi.h), and Chromium
#                           (tests/report.rs opens `qsd report`'s page headless), EGL +
#                           Mesa (MuJoCo frames offscreen), from Debian through apt-get,
#                           only when one is missing
# Then: cargo test --features mujoco; cargo test --features atari; cargo test --features mpi
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)

python=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$python" -m venv .venv
fi
.venv/bin/pip install -q numpy "gymnasium==1.4.0" "mujoco==3.17.0" "ale-py==0.12.1" \
  "opencv-python-headless==5.1.0.95" imageio packaging
# The Python package (python/, issue 14): maturin builds it, pytest tests it,
# pyribs (+ matplotlib for its heatmap) runs examples/python/pyribs_cma_me.py.
.venv/bin/pip install -q "maturin==1.16.0" "pytest==9.2.0" "ribs[visualize]==0.12.2"

lib=.deps/mujoco/lib
if [ ! -f "$lib/libmujoco.so.3.17.0" ]; then
  mkdir -p .deps/wheels "$lib"
  .venv/bin/pip download -q --no-deps --only-binary=:all: --platform manylinux_2_28_x86_64 \
    --python-version 3.11 --implementation cp "mujoco==3.17.0" -d .deps/wheels
  wheel=$(ls .deps/wheels/mujoco-3.17.0-*.whl | head -n1)
  tmp=$(mktemp -d)
  .venv/bin/python -m zipfile -e "$wheel" "$tmp"
  cp "$tmp/mujoco/libmujoco.so.3.17.0" "$lib/"
  rm -rf "$tmp"
fi
ln -sfn libmujoco.so.3.17.0 "$lib/libmujoco.so"

assets=.deps/mujoco/assets
mkdir -p "$assets"
src=$(.venv/bin/python -c "import gymnasium, os; print(os.path.join(os.path.dirname(gymnasium.__file__), 'envs', 'mujoco', 'assets'))")
cp "$src/hopper.xml" "$src/walker2d_v5.xml" "$src/humanoid.xml" "$assets/"

# ALE sources for the `atari` feature. `--no-binary=ale-py` (not :all:, which
# would also force the sdist's build requirements, jax included, to build
# from source) fetches the sdist; pip only reads its metadata, no CMake runs.
ale=.deps/atari/ale-src
if [ ! -f "$ale/ale/ale_interface.hpp" ]; then
  mkdir -p .deps/sdists
  if [ ! -f .deps/sdists/ale_py-0.12.1.tar.gz ]; then
    .venv/bin/pip download -q --no-deps --no-binary=ale-py "ale-py==0.12.1" -d .deps/sdists
  fi
  tmp=$(mktemp -d)
  tar xzf .deps/sdists/ale_py-0.12.1.tar.gz -C "$tmp"
  rm -rf "$ale" && mkdir -p "$ale"
  cp -r "$tmp/ale_py-0.12.1/src/ale" "$ale/"
  rm -rf "$tmp"
fi

# ROMs from the installed ale-py wheel.
roms=.deps/atari/roms
mkdir -p "$roms"
romsrc=$(.venv/bin/python -c "import ale_py, os; print(os.path.join(os.path.dirname(ale_py.__file__), 'roms'))")
for game in ms_pacman boxing fishing_derby ice_hockey riverraid; do
  cp "$romsrc/$game.bin" "$roms/"
done

# OpenMPI and what rsmpi's build needs (feature `mpi`): mpicc for the
# compile flags, libclang + clang's headers for bindgen. Debian's packages,
# installed only when missing so that a re-run does not touch apt.
# Chromium: tests/report.rs opens the HTML report in it headless (~30 s
# to fetch and install). EGL and Mesa's software GL: `qsd render` draws
# MuJoCo offscreen through them (feature `mujoco`, no display or GPU needed).
# (Elsewhere than Debian/Ubuntu: install OpenMPI, libclang, Chromium and EGL by hand.)
mpi_pkgs=(openmpi-bin libopenmpi-dev libclang-dev clang chromium libegl1 libegl-mesa0 libgl1-mesa-dri)
missing=()
if command -v dpkg-query >/dev/null 2>&1 && command -v apt-get >/dev/null 2>&1; then
  for p in "${mpi_pkgs[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
fi
if [ ${#missing[@]} -gt 0 ]; then
  if [ "$(id -u)" -eq 0 ]; then
    apt=(apt-get)
  elif command -v sudo >/dev/null 2>&1; then
    apt=(sudo apt-get)
  else
    echo "setup: the \`mpi\` feature and tests/report.rs need ${missing[*]}; install them as root (apt-get install ${missing[*]})" >&2
    apt=()
  fi
  if [ ${#apt[@]} -gt 0 ]; then
    "${apt[@]}" update -q
    DEBIAN_FRONTEND=noninteractive "${apt[@]}" install -y -q --no-install-recommends "${missing[@]}"
  fi
fi

echo "setup done: libmujoco in $root/$lib, assets in $root/$assets, ALE sources in $root/$ale, ROMs in $root/$roms"
