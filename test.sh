#!/usr/bin/env bash
# The tests in one command, the README's second, on a fresh machine of a stock distribution:
# the Python packages the tests use (etic/tests/support/requirements.txt) go into a virtual
# environment of the project's own, TARGET/py, never into the system's Python, which Debian 12
# and Ubuntu 23.04 on refuse to pip into (PEP 668, "externally-managed-environment"); then every
# test the project has, run with that environment's interpreter (ETIC_TEST_PYTHON): the
# workspace's, then the Zenoh bridge's (bridge/, a workspace of its own, built in the same target
# directory with its TLS link, `--features tls`; its tests use the workspace's binaries there).
#
#   ./test.sh                           every test: the workspace's, then the bridge's
#   ./test.sh [CARGO TEST ARGUMENTS]    the workspace's only, these arguments replacing
#                                       --workspace, e.g. ./test.sh -p etic --test real_loop foreign_plant
#   ./test.sh --bridge [ARGUMENTS]      the bridge's only (after building the workspace's binaries
#                                       its tests run), e.g. ./test.sh --bridge --test docs
#
# ETIC_PYTHON names the interpreter the environment is made from (default: python3 on PATH; CI
# uses Debian's /usr/bin/python3). The environment is made again when that interpreter or the
# requirements change, and is otherwise reused: a second run needs no network.
#
# ETIC_TEST_LINT=1 (CI sets it) also lints the bridge, in the build its tests need: clippy-driver
# compiles the bridge's own crates (library, binary, tests) as `cargo clippy` has it do, every
# lint an error, while Zenoh's crates are built once; `cargo clippy` would first check them all
# in a build of their own that nothing reuses. Off by default: a newcomer's command tests, and
# does not fail on a lint a newer clippy adds or for want of the clippy component.
#
# Exit 2 for an ETIC_PYTHON that is no Python 3, 3 when no environment can be made (or
# ETIC_TEST_LINT=1 finds no clippy-driver); else the first failing cargo's exit code, 0 when
# every test passed. Every test binary runs even when one failed (`--no-fail-fast`), the bridge's
# too when the workspace's failed, so that one run shows every failure.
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

# The bridge's tests with arguments "$@", linted when ETIC_TEST_LINT=1.
bridge_tests() {
    local lint=()
    if [ "${ETIC_TEST_LINT:-}" = 1 ]; then
        local driver
        if ! driver="$(command -v clippy-driver)"; then
            echo "test.sh: ETIC_TEST_LINT=1 lints the bridge with clippy-driver, which is not on" \
                "PATH (rustup component add clippy)" >&2
            exit 3
        fi
        lint=(RUSTC_WORKSPACE_WRAPPER="$driver" CLIPPY_ARGS="-D__CLIPPY_HACKERY__warnings__CLIPPY_HACKERY__")
    fi
    env ${lint[@]+"${lint[@]}"} \
        cargo test --manifest-path bridge/Cargo.toml --target-dir "$target" --features tls "$@"
}

if [ "${1:-}" = --bridge ]; then
    shift
    cargo build --workspace --bins
    bridge_tests "$@"
elif [ $# -gt 0 ]; then
    cargo test "$@"
else
    status=0
    cargo test --workspace --no-fail-fast || status=$?
    bridge_tests --no-fail-fast || { bridge=$?; [ "$status" -ne 0 ] || status=$bridge; }
    exit "$status"
fi
