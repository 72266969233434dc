#!/usr/bin/env bash
# The Ray executor's tests (ffi/python/tests/test_ray_study.py) with Ray installed, so none
# of them skips:
#  1. the virtualenv .venv of the repository root (created if missing), with the package's
#     test dependencies and its `ray` extra (ray[default]);
#  2. the turncoat binary in release (the tests run studies with it);
#  3. pytest on test_ray_study.py (a local Ray instance of 2 CPUs). Extra arguments go to pytest.
# Exits non-zero when any step or test fails.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
venv="$root/.venv"

if [ ! -x "$venv/bin/python" ]; then
    echo "== creating $venv"
    "${PYTHON:-python3}" -m venv "$venv"
fi
echo "== python dependencies with ray"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check \
    "numpy==2.4.6" "gymnasium==1.4.0" "pettingzoo==1.27.0" "pytest==9.2.0" "ray[default]==2.61.0"

echo "== building turncoat (release)"
(cd "$root" && cargo build --release -p turncoat --bin turncoat)
export TURNCOAT_BIN="${CARGO_TARGET_DIR:-$root/target}/release/turncoat"

echo "== pytest (Ray executor)"
cd "$root/ffi/python"
exec "$venv/bin/python" -m pytest -p no:cacheprovider tests/test_ray_study.py "$@"
