#!/usr/bin/env bash
# Builds the Python package (python/, feature `python`) into .venv and runs
# its pytest suite (python/tests) against target/debug/qsd. Extra arguments
# go to pytest. scripts/test.sh calls this after the cargo tests.
set -euo pipefail
cd "$(dirname "$0")/.."
export VIRTUAL_ENV="$PWD/.venv" PATH="$PWD/.venv/bin:$PATH"
[ -x target/debug/qsd ] || cargo build --quiet
(cd python && maturin develop --quiet)
set +e
python -m pytest -q python/tests "$@"
rc=$?
set -e
# pytest exits 5 when it collected nothing: that is a failure here, not a pass.
if [ "$rc" = 5 ]; then
  echo "error: pytest collected no tests from python/tests" >&2
  exit 1
fi
exit "$rc"
