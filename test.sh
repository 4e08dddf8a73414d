#!/usr/bin/env bash
# The tests in one command, the README's second, on a fresh machine of a stock distribution:
# the Python packages the tests use (etic/tests/support/requirements.txt) go into a virtual
# environment of the project's own, TARGET/py, never into the system's Python, which Debian 12
# and Ubuntu 23.04 on refuse to pip into (PEP 668, "externally-managed-environment"); then every
# test of the workspace, run with that environment's interpreter (ETIC_TEST_PYTHON).
#
#   ./test.sh [CARGO TEST ARGUMENTS]    e.g. ./test.sh -p etic --test real_loop foreign_plant
#
# Arguments replace cargo test's default, --workspace.
#
# ETIC_PYTHON names the interpreter the environment is made from (default: python3 on PATH; CI
# uses Debian's /usr/bin/python3). The environment is made again when that interpreter or the
# requirements change, and is otherwise reused: a second run needs no network. Exit 2 for an
# ETIC_PYTHON that is no Python 3, 3 when no environment can be made, else cargo's exit code.
set -euo pipefail
cd "$(dirname "$0")"

base_python="${ETIC_PYTHON:-python3}"
target="${CARGO_TARGET_DIR:-target}"
case "$target" in /*) ;; *) target="$PWD/$target" ;; esac
venv="$target/py"
requirements=etic/tests/support/requirements.txt

# Made from, and made for: the base interpreter's own path and version, and the requirements.
if ! made_from="$("$base_python" -c 'import sys; print(sys.executable, sys.version.split()[0])' 2>/dev/null)"; then
    echo "test.sh: ETIC_PYTHON=$base_python: not a Python 3 interpreter that runs" >&2
    exit 2
fi
stamp="$made_from $(cksum <"$requirements")"
if [ "$(cat "$venv/etic-made-from" 2>/dev/null)" != "$stamp" ]; then
    echo "test.sh: making the tests' Python environment $venv from $made_from" >&2
    # Debian and Ubuntu ship venv's pip bootstrap (ensurepip) apart, in python3-venv.
    if ! "$base_python" -m venv --clear "$venv"; then
        echo "test.sh: $base_python cannot make a virtual environment at $venv; on Debian or" \
            "Ubuntu install python3-venv (sudo apt install python3-venv)" >&2
        exit 3
    fi
    "$venv/bin/python3" -m pip install --quiet --disable-pip-version-check -r "$requirements"
    echo "$stamp" >"$venv/etic-made-from"
fi
export ETIC_TEST_PYTHON="$venv/bin/python3"

if [ $# -eq 0 ]; then
    set -- --workspace
fi
cargo test "$@"
