#!/usr/bin/env bash
# Makes the benchmarks' Python environment TARGET/py-bench (default target/, or CARGO_TARGET_DIR)
# with bench/reference/requirements.txt (SciPy and numpy for etm1_scipy.py), never installing
# into the system's Python (Debian and Ubuntu refuse it: PEP 668). `etic bench sim-speed` runs
# its SciPy rows with TARGET/py-bench/bin/python3 when it exists beside the binary
# (TARGET/release/etic-bench), else ETIC_BENCH_PYTHON, else python3 on PATH.
#
# The environment is made again when the base interpreter (ETIC_PYTHON, default python3) or the
# requirements change, and is otherwise reused. Exit 2 for an ETIC_PYTHON that is no Python 3,
# 3 when no environment can be made.
set -euo pipefail
cd "$(dirname "$0")/../.."

base_python="${ETIC_PYTHON:-python3}"
target="${CARGO_TARGET_DIR:-target}"
case "$target" in /*) ;; *) target="$PWD/$target" ;; esac
venv="$target/py-bench"
requirements=bench/reference/requirements.txt

if ! made_from="$("$base_python" -c 'import sys; print(sys.executable, sys.version.split()[0])' 2>/dev/null)"; then
    echo "venv.sh: ETIC_PYTHON=$base_python: not a Python 3 interpreter that runs" >&2
    exit 2
fi
stamp="$made_from $(cksum <"$requirements")"
if [ "$(cat "$venv/etic-made-from" 2>/dev/null)" != "$stamp" ]; then
    echo "venv.sh: making the benchmarks' Python environment $venv from $made_from" >&2
    if ! "$base_python" -m venv --clear "$venv"; then
        echo "venv.sh: $base_python cannot make a virtual environment at $venv; on Debian or" \
            "Ubuntu install python3-venv (sudo apt install python3-venv)" >&2
        exit 3
    fi
    "$venv/bin/python3" -m pip install --quiet --disable-pip-version-check -r "$requirements"
    echo "$stamp" >"$venv/etic-made-from"
fi
echo "$venv/bin/python3"
