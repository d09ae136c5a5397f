#!/usr/bin/env bash
# Puts habitat-lab (from the Python package registry, in a virtual environment under
# ~/.cache/ferret/) beside a dataset ferret exports and loads it with habitat-lab's own
# ObjectNavDatasetV1 (check.py). habitat-lab 0.3.x needs Python 3.9 or 3.10 (its dataclass
# configs fail on 3.11). Skips, saying so, when no such Python or no registry is at hand.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
python=""
# pyenv's shims answer for versions that are installed but not selected: try them directly.
for p in python3.9 python3.10 python3 "${PYENV_ROOT:-$HOME/.pyenv}"/versions/3.9*/bin/python3 \
    "${PYENV_ROOT:-$HOME/.pyenv}"/versions/3.10*/bin/python3; do
    if command -v "$p" >/dev/null 2>&1 &&
        "$p" -c 'import sys; sys.exit(0 if (3, 9) <= sys.version_info[:2] <= (3, 10) else 1)' 2>/dev/null; then
        python="$p"
        break
    fi
done
if [ -z "$python" ]; then
    echo "habitat-lab check: SKIPPED (needs Python 3.9 or 3.10 for habitat-lab 0.3; none found)"
    exit 0
fi
venv="${FERRET_CACHE:-$HOME/.cache/ferret}/habitat-lab-venv"
if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -c 'import habitat' 2>/dev/null; then
    rm -rf "$venv"
    "$python" -m venv "$venv"
    if ! "$venv/bin/pip" install -q "habitat-lab==0.3.320250127" >"$venv.log" 2>&1; then
        echo "habitat-lab check: SKIPPED (pip could not install habitat-lab; see $venv.log)"
        rm -rf "$venv"
        exit 0
    fi
fi
data="$(mktemp -d)"
trap 'rm -rf "$data"' EXIT
(cd "$repo" && cargo run --locked -q -- episodes generate smoke --out "$data/smoke")
"$venv/bin/python" "$here/check.py" "$data/smoke" smoke
