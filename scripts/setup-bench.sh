#!/usr/bin/env bash
# Opt-in: installs PyTorch into the project venv (.venv, made by
# scripts/setup.sh) for scripts/td3_torch.py and scripts/bench-td3, the
# side-by-side TD3 peer. Not run by setup.sh or CI: it downloads ~0.5 GB.
#   scripts/setup-bench.sh [--with-cuda]
# The PyPI wheel of torch lists the CUDA runtime (cuda-toolkit, cudnn, nccl,
# triton: several GB) as dependencies, but its CPU path does not load them,
# so by default this installs the torch wheel without its dependencies, then
# its pure-Python ones, and checks that a CPU matmul and a backward pass run.
# --with-cuda installs torch with everything it lists instead.
set -euo pipefail
cd "$(dirname "$0")/.."
py=.venv/bin/python
[ -x "$py" ] || { echo "no .venv: run scripts/setup.sh first" >&2; exit 1; }
version="2.15.0"
if [ "${1:-}" = "--with-cuda" ]; then
  "$py" -m pip install -q "torch==$version"
else
  "$py" -m pip install -q --no-deps "torch==$version"
  "$py" -m pip install -q filelock "typing-extensions>=4.13.0" "setuptools>=77.0.3" \
    "sympy>=1.13.3" "networkx>=2.5.1" jinja2 "fsspec>=0.8.5"
fi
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
