#!/usr/bin/env bash
# Tests of the Python package (PettingZoo environments over libturncoat):
#  1. creates a virtualenv at .venv in the repository root if it is missing;
#  2. installs the pinned test dependencies into it;
#  3. builds the C library in release (cargo build --release -p turncoat-ffi);
#  4. runs pytest on ffi/python/tests with that library. Extra arguments go to pytest.
# Exits non-zero when any step or test fails.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
venv="$root/.venv"

if [ ! -x "$venv/bin/python" ]; then
    echo "== creating $venv"
    "${PYTHON:-python3}" -m venv "$venv"
fi
echo "== python dependencies"
# Versions checked together on Python 3.11; pettingzoo's parallel_api_test is the peer suite.
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check \
    "numpy==2.4.6" "gymnasium==1.4.0" "pettingzoo==1.27.0" "pytest==9.2.0"

echo "== building libturncoat (release)"
(cd "$root" && cargo build --release -p turncoat-ffi --lib)
export TURNCOAT_LIB="${CARGO_TARGET_DIR:-$root/target}/release/libturncoat.so"

echo "== pytest"
cd "$root/ffi/python"
exec "$venv/bin/python" -m pytest -p no:cacheprovider "$@"
