#!/usr/bin/env bash
# The Python package check: builds `python/` with maturin into a virtual environment it makes
# and runs its pytest tests. Says SKIPPED (exit 0) when python3, venv or the packages it needs
# (maturin, pytest, numpy, gymnasium, pandas) cannot be had; fails when the build or a test fails.
set -euo pipefail
cd "$(dirname "$0")/../.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/ferret/target}"
VENV="${FERRET_PY_VENV:-$HOME/.cache/ferret/python-venv}"
if ! command -v python3 >/dev/null 2>&1; then
    echo "python check: SKIPPED (no python3)"; exit 0
fi
if ! python3 -m venv "$VENV" >/dev/null 2>&1; then
    echo "python check: SKIPPED (python3 cannot make a virtual environment)"; exit 0
fi
if ! "$VENV/bin/python" -m pip install -q --disable-pip-version-check "maturin>=1.7,<2" pytest numpy gymnasium pandas >/dev/null 2>&1; then
    echo "python check: SKIPPED (cannot install maturin, pytest, numpy, gymnasium and pandas with pip)"; exit 0
fi
# The same dev profile as `cargo test`, so only the package crate is built anew.
# A failed build must fail the check: the venv would still hold the last good package.
LOG="$(mktemp)"
if ! (cd python && VIRTUAL_ENV="$VENV" PATH="$VENV/bin:$PATH" maturin develop --locked --quiet >"$LOG" 2>&1); then
    cat "$LOG"; echo "python check: FAILED (maturin could not build the package)"; exit 1
fi
grep -v "^📦\|^🔗\|^🐍\|^💻\|^✏️\|^🛠" "$LOG" || true
rm -f "$LOG"
"$VENV/bin/python" -c "import ferret._native" || { echo "python check: FAILED (the package does not import)"; exit 1; }
cargo build --locked --quiet --bin ferret
FERRET_BIN="$CARGO_TARGET_DIR/debug/ferret" "$VENV/bin/python" -m pytest -q -p no:cacheprovider python/tests
echo "python check: PASSED (the package built with maturin; its pytest tests passed)"
