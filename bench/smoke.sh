#!/usr/bin/env bash
# Smoke test of every benchmark at a tiny size, run by .ci/run after the test suite. It fails on
# gross breakage only: a benchmark that exits with an error, prints no JSON or runs past 60 s, or a
# spinning transport slower than 50 us at p50 on a machine with two CPUs or more (the symptom of
# ping and pong sharing one CPU, issue 9). It never judges a fine timing figure.
#
# Usage: bench/smoke.sh [PATH/TO/etic-bench]   (default target/release/etic-bench; .ci/run passes
# the debug build, which is fast enough for bounds this coarse)
set -euo pipefail
cd "$(dirname "$0")/.."
bench=${1:-target/release/etic-bench}
[[ -x $bench ]] || { echo "smoke: $bench is not built (cargo build --release --workspace)" >&2; exit 2; }
out=$(mktemp -d)   # private (0700, random name); removed on the way out
trap 'rm -rf "$out"' EXIT
failed=0
started=$SECONDS

# run NAME ALLOWED_EXIT_CODES ARGS...: one benchmark, at most 60 s, its JSON kept as NAME.json.
run() {
    local name=$1 allowed=$2 t0=$SECONDS rc=0
    shift 2
    timeout --kill-after=5 60 "$bench" "$@" --json >"$out/$name.json" 2>"$out/$name.err" || rc=$?
    if [[ $rc == 124 || $rc == 137 ]]; then
        echo "smoke: FAIL $name ran past 60 s: etic-bench $*" >&2
        failed=1
    elif [[ " $allowed " != *" $rc "* ]]; then
        echo "smoke: FAIL $name exited $rc: etic-bench $*" >&2
        tail -5 "$out/$name.err" >&2
        failed=1
    else
        echo "smoke: ok $name (exit $rc, $((SECONDS - t0)) s)"
    fi
}

run latency "0" latency --round-trips 2000
# Exit 1 would be a loop that violated its bound: a finding, not a breakage.
run loop "0 1" loop --speeds 10 --replicas 1,2 --impulses 20
run faults "0" faults --seeds 1
run sim-speed "0" sim-speed --repeat 3 --horizon 10 --no-scipy
run jitter "0" jitter --seconds 0.5
run observers "0" observers --speeds 100 --rounds 1 --horizon 100
run campaign "0" campaign --systems 2 --horizon 5 --jobs 2

python3 - "$out" <<'PY' || failed=1
import json, os, sys
out = sys.argv[1]
bad = []
docs = {}
for name in ["latency", "loop", "faults", "sim-speed", "jitter", "observers", "campaign"]:
    path = os.path.join(out, name + ".json")
    try:
        with open(path) as f:
            docs[name] = json.load(f)
    except (OSError, ValueError) as e:
        bad.append(f"{name}: no JSON document ({e})")
lat = docs.get("latency")
if lat is not None:
    # The CPUs this machine lets the bench use (older benches do not report them).
    allowed = lat.get("allowed_cpus") or sorted(os.sched_getaffinity(0))
    for row in lat.get("rows", []):
        name = row.get("transport", "")
        spins = row.get("key") in ("floor", "iceoryx2", "iceoryx2-payload", "spin") or (
            "key" not in row and (name.startswith(("floor", "iceoryx2")) or name.endswith("spin")))
        if spins:
            p50 = row["one_way_ns"]["p50"]
            print(f"smoke: latency {row['transport']}: p50 {p50} ns, ran on "
                  f"{row.get('ping_cpus')} | {row.get('pong_cpus')}")
            if len(allowed) >= 2 and p50 > 50_000:
                bad.append(f"latency {row['transport']}: p50 {p50} ns > 50 us with "
                           f"{len(allowed)} CPUs (ran on {row.get('ping_cpus')} | "
                           f"{row.get('pong_cpus')}): ping and pong share a CPU?")
loop = docs.get("loop")
if loop is not None and not loop.get("rows"):
    bad.append("loop: no row")
observers = docs.get("observers")
if observers is not None and len(observers.get("summary", [])) != 3:
    bad.append("observers: not one summary per observer (none, record, watch)")
campaign = docs.get("campaign")
if campaign is not None and [t.get("family") for t in campaign.get("families", [])] != ["linear", "formula"]:
    bad.append("campaign: not one timing per family (linear, formula)")
for msg in bad:
    print("smoke: FAIL " + msg, file=sys.stderr)
sys.exit(1 if bad else 0)
PY
echo "smoke: $((SECONDS - started)) s in all"
if [[ $failed != 0 ]]; then
    echo "smoke: FAILED" >&2
    exit 1
fi
