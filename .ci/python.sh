#!/usr/bin/env bash
# The Python package (python/): its Rust crate's formatting and lints, then `pip install ./python`
# in a fresh virtual environment and its pytest suite, compared with the release binary that
# `cargo test --release` built. The bindings build into the root target directory, which already
# holds the release builds of the shared dependencies (about 1-2 min more on 2 cores).
set -euo pipefail
cd "$(dirname "$0")/.."

python="${PYTHON:-python3}"
if ! command -v "${python}" >/dev/null 2>&1 \
    || ! "${python}" -c 'import sys; sys.exit(sys.version_info < (3, 10))'; then
    if [ "${CI:-}" = "true" ] && [ -z "${REGCLOTH_SKIP_PYTHON:-}" ]; then
        echo "error: the Python package needs python3 >= 3.10 (set REGCLOTH_SKIP_PYTHON=1 to skip)" >&2
        exit 1
    fi
    echo "python3 >= 3.10 not found: skipping the Python package"
    exit 0
fi
"${python}" --version

export CARGO_TARGET_DIR="${PWD}/target"
export PYO3_PYTHON="$(command -v "${python}")"

echo "-- cargo fmt (python/) -- --check"
cargo fmt --manifest-path python/Cargo.toml -- --check
echo "-- cargo clippy (python/) --all-targets -- -D warnings"
cargo clippy --manifest-path python/Cargo.toml --all-targets -- -D warnings

venv="$(mktemp -d)/venv"
trap 'rm -rf "$(dirname "${venv}")"' EXIT
"${python}" -m venv "${venv}"
pip=("${venv}/bin/python" -m pip --disable-pip-version-check)
start=$(date +%s)
echo "-- pip install ./python pytest numpy"
"${pip[@]}" install --quiet ./python pytest numpy
echo "   built and installed in $(( $(date +%s) - start )) s"
if ! "${pip[@]}" install --quiet scikit-learn; then
    echo "scikit-learn does not install here: its tests are skipped"
fi
echo "-- pytest python/tests"
REGCLOTH_REQUIRE_CLI=1 REGCLOTH_BIN="${PWD}/target/release/regcloth" "${venv}/bin/python" -m pytest -q python/tests
