#!/bin/sh
# The loop over shared memory against the loop across two host domains over etic-bridge, side by
# side and alternated: the same binaries started by hand. SPEED, HORIZON, ROUNDS, EXTRA (run flags).
D=$(cd "$(dirname "$0")/.." && pwd)/target/release
# Reports in a private directory of random name (mode 0700), removed at the end.
T=$(mktemp -d)
trap 'kill $(jobs -p) 2>/dev/null; rm -rf "$T"' EXIT INT TERM
for r in $(seq 1 ${ROUNDS:-2}); do
for mode in shm zenoh; do
ID=tab$$r$mode
RUN="--run-id $ID --speed ${SPEED:-10} --horizon ${HORIZON:-200} ${EXTRA}"
HA=""; HB=""
if [ $mode = zenoh ]; then
  # Plain TCP on 127.0.0.1 (what the figures measured), the run's link secret in $T.
  P=$(python3 -c "import socket;s=socket.socket();s.bind(('127.0.0.1',0));print(s.getsockname()[1])")
  $D/etic-bridge secret $T/$ID.secret 2>/dev/null
  L="--insecure-tcp --secret-file $T/$ID.secret"
  $D/etic-bridge run --side plant --host a --listen tcp/127.0.0.1:$P $L --json -- $RUN > $T/$ID.ba.json 2>/dev/null &
  $D/etic-bridge run --side control --host b --connect tcp/127.0.0.1:$P $L --json -- $RUN > $T/$ID.bb.json 2>/dev/null &
  HA="--host a"; HB="--host b"
fi
$D/plant $RUN $HA --json > $T/$ID.plant.json 2>/dev/null &
$D/trigger $RUN $HB --json > $T/$ID.trigger.json 2>/dev/null &
$D/actuator $RUN $HB --json > $T/$ID.actuator.json 2>/dev/null &
wait
python3 - $T/$ID $mode <<'PY'
import json,sys
i,mode=sys.argv[1:]
p=json.load(open(f'{i}.plant.json')); t=json.load(open(f'{i}.trigger.json')); a=json.load(open(f'{i}.actuator.json'))
d=[x['real_delay'] for x in p['part']['impulses']]
viol=sum(1 for x in d if x>=0.057817894106057116)
st=t['latency'].get('state',{}); im=p['latency'].get('impulse',{})
line=f"{mode:5} impulses {len(d)} violations {viol} max delay {max(d):.5f} state hop p50/p99/max {st.get('p50',0)/1e3:.0f}/{st.get('p99',0)/1e3:.0f}/{st.get('max',0)/1e3:.0f} us impulse hop p50/p99/max {im.get('p50',0)/1e3:.0f}/{im.get('p99',0)/1e3:.0f}/{im.get('max',0)/1e3:.0f} us"
if mode=='zenoh':
    b=json.load(open(f'{i}.bb.json')); c=b['clock']; line+=f" clock {c['offset_ns']/1e3:+.1f}+-{c['uncertainty_ns']/1e3:.1f} us"
print(line)
PY
done; done
