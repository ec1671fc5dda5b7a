#!/bin/bash
# Instructions per request of `fastcal serve` (issue 14; load-independent, docs/benchmarks.md):
# runs the server under valgrind --tool=callgrind on DB, sends WARMUP then N POST /v1/query
# from one keep-alive Python client (outside valgrind: server side only) and dumps the
# counters after the warm-up and after the N requests; per request = Ir(second dump) / N.
#
# Usage: benchmarks/service_instructions.sh FASTCAL DB OUT_DIR [json|binary] [N] [WARMUP]
# Writes OUT_DIR/callgrind.out.<pid>.2 (the measured part: read it with callgrind_annotate)
# and prints "instructions per request: ...".
set -euo pipefail
fastcal=$1 db=$2 out=$3 kind=${4:-json} n=${5:-400} warmup=${6:-200}
py=${PYTHON:-/usr/bin/python3}
mkdir -p "$out"
port=$($py -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
valgrind --tool=callgrind --callgrind-out-file="$out/callgrind.out.%p" \
  "$fastcal" serve --db "$db" --port "$port" --http-threads 4 --log-level warn 2>"$out/server.log" &
vg=$!
trap 'kill $vg 2>/dev/null || true' EXIT
$py - "$port" "$kind" "$n" "$warmup" "$vg" <<'EOF'
import http.client, json, subprocess, sys, time
port, kind, n, warmup, pid = int(sys.argv[1]), sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
for _ in range(600):
    try:
        c = http.client.HTTPConnection("127.0.0.1", port, timeout=120); c.request("GET", "/healthz"); c.getresponse().read(); break
    except OSError:
        time.sleep(0.5)
else:
    sys.exit("service_instructions: the server did not come up")
headers = {"Content-Type": "application/json"}
if kind == "binary": headers["Accept"] = "application/octet-stream"
def send(k):
    f = (k % 1000) / 1000  # inside the small test database's patch (azimuth ~30, zenith ~15 deg) and the full cap
    body = json.dumps({"azimuth_deg": 28.0 + 4.0 * f, "zenith_deg": 13.0 + 4.0 * f, "temperature_c": 10.0 + 10.0 * f})
    c.request("POST", "/v1/query", body, headers); r = c.getresponse(); r.read()
    if r.status != 200: sys.exit(f"service_instructions: HTTP {r.status}")
for k in range(warmup): send(k)
subprocess.run(["callgrind_control", "--dump=warmup", pid], check=True, stdout=subprocess.DEVNULL)
for k in range(n): send(warmup + k)
subprocess.run(["callgrind_control", "--dump=measured", pid], check=True, stdout=subprocess.DEVNULL)
EOF
kill -TERM $vg; wait $vg || true
trap - EXIT
f=$(ls -t "$out"/callgrind.out.*.2 | head -1)
ir=$(grep -m1 '^summary:' "$f" | awk '{print $2}')
echo "$kind: $ir instructions for $n requests; instructions per request: $((ir / n)) ($f)"
