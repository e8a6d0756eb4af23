#!/usr/bin/env bash
# Opt-in: installs PyTorch into the project venv (.venv, made by
# scripts/setup.sh) for scripts/td3_torch.py and scripts/bench-td3, the
# side-by-side TD3 peer, and scripts/ppo_torch.py / scripts/bench-ppo (PPO).
# Not run by setup.sh or CI (it downloads ~3 GB).
#   scripts/setup-bench.sh
# PyPI's torch wheel (the CPU-only index is not reachable from every machine)
# lists the CUDA runtime as dependencies and will not import without it
# (without them: "ValueError: libcublasLt.so.*[0-9] not found"), so this
# installs all of it: ~3 GB downloaded, ~5.2 GB in .venv (torch 1.2 GB,
# nvidia-* 3.0 GB, triton 1.0 GB; measured with torch 2.15.0). Only the CPU
# path is used. Then it checks that a CPU forward and backward pass run.
set -euo pipefail
cd "$(dirname "$0")/.."
py=.venv/bin/python
[ -x "$py" ] || { echo "no .venv: run scripts/setup.sh first" >&2; exit 1; }
"$py" -m pip install -q "torch==2.15.0"
# scripts/ppo_torch.py's Atari peer: Gymnasium's AtariPreprocessing resizes with OpenCV.
"$py" -m pip install -q "opencv-python-headless==5.1.0.95"
"$py" - <<'EOF'
import torch
torch.set_num_threads(1)
x = torch.randn(256, 17, requires_grad=True)
w = torch.nn.Linear(17, 256)
w(x).relu().sum().backward()
assert x.grad is not None and torch.isfinite(x.grad).all()
print(f"torch {torch.__version__} CPU ok (threads {torch.get_num_threads()})")
EOF
du -sh "$("$py" -c 'import torch, os; print(os.path.dirname(torch.__file__))')" | sed 's/^/installed size: /'
