#!/bin/bash
# System calls and context switches per request of the stroke service (issue 14;
# load-independent, docs/benchmarks.md): starts `fastcal serve` on DB, attaches
# runs SERVICE_BENCH's clients against it (--connect, one client thread, --sections
# latency) twice: first plain, reading the server's context switches (voluntary +
# involuntary, summed over its threads, /proc/PID/task/*/status) before and after (the
# bench prints its client thread's own), then with `strace -f -c` attached to the server
# and running the client: the system calls. Per request = count / requests sent (the
# bench's 200 warm-up + N).
#
# Usage: benchmarks/service_syscalls.sh FASTCAL SERVICE_BENCH DB OUT_DIR [json|binary] [lean|httplib] [N] [PROBES]
#   PROBES: patch (default; the small test database of tests/service_make_test_db) or cap.
# Writes OUT_DIR/{server,client}.strace (strace -c tables) and prints the per-request figures.
set -euo pipefail
fastcal=$1 bench=$2 db=$3 out=$4 kind=${5:-json} client=${6:-lean} n=${7:-2000} probes=${8:-patch}
py=${PYTHON:-/usr/bin/python3}
mkdir -p "$out"
port=$($py -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
"$fastcal" serve --db "$db" --port "$port" --http-threads 16 --log-level warn 2>"$out/server.log" &
srv=$!
trap 'kill $srv 2>/dev/null || true' EXIT
$py - "$port" <<'PY'
import http.client, sys, time
for _ in range(600):
    try:
        c = http.client.HTTPConnection("127.0.0.1", int(sys.argv[1]), timeout=120); c.request("GET", "/readyz"); c.getresponse().read(); break
    except OSError:
        time.sleep(0.5)
else:
    sys.exit("service_syscalls: the server did not come up")
PY
switches() {  # voluntary + involuntary context switches of all threads of $1
  cat /proc/"$1"/task/*/status 2>/dev/null | awk '/ctxt_switches/ {s += $2} END {print s}'
}
run_client() {
  "$@" "$bench" --connect "$port" --sections latency --clients "$client" --answers "$kind" --queries "$n" --probes "$probes"
}
# 1. Without strace (ptrace stops would add context switches): the context switches.
perf stat -e context-switches,cpu-migrations,page-faults -x, -o "$out/server.perf" -p "$srv" 2>/dev/null &
pf=$!
sleep 0.5
s0=$(switches "$srv")
run_client >"$out/client_plain.txt"
s1=$(switches "$srv")
kill -INT $pf 2>/dev/null || true; wait $pf 2>/dev/null || true
# 2. Under strace: the system calls.
strace -f -c -o "$out/server.strace" -p "$srv" 2>/dev/null &
st=$!
sleep 1
run_client strace -f -c -o "$out/client.strace" >"$out/client.txt"
kill -INT $st 2>/dev/null || true; wait $st 2>/dev/null || true
kill -TERM $srv; wait $srv || true
trap - EXIT
req=$((n + 200))
echo "$kind answers, $client client, $req requests (load $(cut -d' ' -f1 /proc/loadavg))"
grep "round trip" "$out/client_plain.txt" || true
awk -v a="$s0" -v b="$s1" -v r=$req 'BEGIN { printf "server context switches per request (all threads, /proc): %.2f\n", (b - a) / r }'
awk -F, -v r=$req '$1 ~ /^[0-9]+$/ { printf "server %s per request (perf stat, all threads): %.2f\n", $3, $1 / r }' "$out/server.perf"
for side in server client; do
  echo "$side system calls per request (strace -f -c; the $side's total includes its idle threads' timeouts):"
  awk -v r=$req 'NR > 2 && $1 !~ /^-/ && NF >= 5 { printf "  %-16s %8.2f\n", $NF, $4 / r }' \
    "$out/$side.strace" | sort -k2 -nr | head -12
done
