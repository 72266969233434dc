#!/usr/bin/env bash
# Tests of the Python package (PettingZoo environments over libturncoat), on the package as a
# user installs it:
#  1. creates the virtualenvs .venv (newest pinned clients) and .venv-old (the oldest
#     PettingZoo that pyproject.toml admits) in the repository root if they are missing;
#  2. installs the pinned test dependencies into each;
#  3. installs the package into each exactly as the README says, `pip install ./ffi/python`
#     from the repository root: pip runs setuptools-rust, which builds libturncoat with cargo
#     (in $CARGO_TARGET_DIR when set, else the workspace's target/, so a warm build is reused)
#     and bundles it in the package;
#  4. builds a wheel (`pip wheel ./ffi/python`) and checks that it carries the library, and
#     that the library carries the shipped victims (one per assets/victims/*.blob);
#  5. runs pytest from ffi/python/tests, so that `import turncoat` finds the installed package
#     and not the source tree: every test file in .venv; test_install.py and the PettingZoo
#     clients' file in .venv-old. .venv has Ray too (the `ray` extra), and the Ray executor's
#     tests and the episode player's (Playwright over the system Chromium) run the release
#     `turncoat` binary, built here. Extra arguments go to both pytest runs.
# Exits non-zero when any step or test fails.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
pip_quiet=(--quiet --disable-pip-version-check)

# Versions checked together on Python 3.11.
# ray[default] is the package's `ray` extra, pinned: the Ray executor's tests run in .venv.
# playwright drives Debian's /usr/bin/chromium in the player's tests (test_view.py); its
# browsers are never downloaded (no `playwright install`).
new_deps=("numpy==2.4.6" "gymnasium==1.4.0" "pettingzoo==1.28.0" "supersuit==3.11.0" "pytest==9.2.0"
    "ray[default]==2.61.0" "playwright==1.65.2")
# The lower bounds of pyproject.toml's dependencies.
old_deps=("numpy==1.24.4" "gymnasium==1.0.0" "pettingzoo==1.24.3" "pytest==9.2.0")
# The build backend pip fetches for `pip install ./ffi/python`, pinned here (not in
# pyproject.toml, whose ranges are for users) through pip's constraint variable.
scratch="$(mktemp -d)"
trap 'rm -rf "$scratch"' EXIT
printf '%s\n' "setuptools==84.2.1" "setuptools-rust==1.14.0" "wheel==0.48.0" >"$scratch/build.txt"

# venv_with PATH DEPS...: creates the virtualenv if missing, installs DEPS and the package.
venv_with() {
    local venv="$1"
    shift
    if [ ! -x "$venv/bin/python" ]; then
        echo "== creating $venv"
        "${PYTHON:-python3}" -m venv "$venv"
    fi
    echo "== $(basename "$venv"): $*"
    "$venv/bin/python" -m pip install "${pip_quiet[@]}" "$@"
    echo "== $(basename "$venv"): pip install ./ffi/python"
    local start=$SECONDS
    (cd "$root" && PIP_CONSTRAINT="$scratch/build.txt" \
        "$venv/bin/python" -m pip install "${pip_quiet[@]}" ./ffi/python)
    echo "   installed in $((SECONDS - start)) s"
}

# setuptools reuses build/lib, where a module deleted from the source would linger.
rm -rf "$root/ffi/python/build"
venv_with "$root/.venv" "${new_deps[@]}"
venv_with "$root/.venv-old" "${old_deps[@]}"

echo "== pip wheel ./ffi/python"
(cd "$root" && PIP_CONSTRAINT="$scratch/build.txt" \
    "$root/.venv/bin/python" -m pip wheel "${pip_quiet[@]}" --no-deps -w "$scratch" ./ffi/python)
"$root/.venv/bin/python" - "$scratch"/turncoat-*.whl "$root/assets/victims" <<'PY'
import ctypes, importlib.machinery, pathlib, sys, tempfile, zipfile
wheel = zipfile.ZipFile(sys.argv[1])
names = wheel.namelist()
bundled = {"turncoat/libturncoat" + s for s in importlib.machinery.EXTENSION_SUFFIXES}
found = bundled.intersection(names)
assert found, f"no library in {sys.argv[1]}: {names}"
library = found.pop()
with tempfile.TemporaryDirectory() as unpacked:
    lib = ctypes.CDLL(wheel.extract(library, unpacked))
    lib.turncoat_shipped_victim_name.restype = ctypes.c_char_p
    lib.turncoat_shipped_victim_name.argtypes = [ctypes.c_size_t]
    victims = []
    while (name := lib.turncoat_shipped_victim_name(len(victims))) is not None:
        victims.append(name.decode())
expected = sorted(p.stem for p in pathlib.Path(sys.argv[2]).glob("*.blob"))
assert sorted(victims) == expected, f"the wheel's library ships {victims}, assets hold {expected}"
print(f"   {sys.argv[1].rsplit('/', 1)[-1]} carries {library} with {len(victims)} shipped victims")
PY

# The Ray executor's tests run studies with the release binary, the player's tests `view`.
(cd "$root" && cargo build --release -p turncoat-host --bin turncoat)
export TURNCOAT_BIN="${CARGO_TARGET_DIR:-$root/target}/release/turncoat"

# The tests must see the bundled library, not one named by the caller's environment.
unset TURNCOAT_LIB
export TURNCOAT_EXPECT_INSTALLED=1
cd "$root/ffi/python/tests"
echo "== pytest (.venv, newest clients)"
"$root/.venv/bin/python" -m pytest -p no:cacheprovider "$@"
echo "== pytest (.venv-old, oldest PettingZoo)"
"$root/.venv-old/bin/python" -m pytest -p no:cacheprovider test_install.py test_clients_pettingzoo.py "$@"
