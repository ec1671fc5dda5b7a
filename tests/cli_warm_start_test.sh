#!/usr/bin/env bash
# `fastcal build --warm-start OLD.h5` (issue 16): on a one-ring patch, a build warm-started
# from the cold database of the same model equals it to the calibration's shape tolerance
# (1e-7 m), is the same table for 1 and 2 threads, and an old database of another
# temperature list is refused with both identities; two warm shards merged equal the
# unsharded warm build; a warm build killed with -9 resumes to
# the same table bit for bit, and a resume with another old database is refused. Usage:
# cli_warm_start_test.sh FASTCAL PYTHON SOURCE_DIR
set -u
fastcal=$1 py=$2 src=$3
. "$(dirname "$0")/cli_lib.sh"
export OPENBLAS_NUM_THREADS=1
# Four temperatures: the chain's first two entries start from the neighbour plus the old
# change, the third and fourth from the extrapolation corrected by the old chain's.
patch="--layout small --small-rings 1 --temperatures-c 10,15,20,25"
"$fastcal" -q build $patch --threads 2 --out "$work/cold.h5"
check "cold patch build" "[ $? -eq 0 ]"
"$fastcal" -q build $patch --threads 2 --warm-start "$work/cold.h5" --out "$work/warm2.h5"
check "warm patch build (2 threads)" "[ $? -eq 0 ]"
"$fastcal" -q build $patch --threads 1 --warm-start "$work/cold.h5" --out "$work/warm1.h5"
check "warm patch build (1 thread)" "[ $? -eq 0 ]"
check "warm equals cold to 1e-7 m, same statuses; 1 and 2 threads give the same table" "'$py' -c \"
import sys, h5py, numpy as np
t = {k: h5py.File('$work/'+k+'.h5','r') for k in ('cold','warm1','warm2')}
s = {k: f['strokes_m'][()] for k, f in t.items()}; a = {k: f['entries/actuator_status'][()] for k, f in t.items()}
d = np.abs(s['cold'] - s['warm2']).max(); print('largest warm-cold difference', d, 'm')
sys.exit(0 if d < 1e-7 and (a['cold'] == a['warm2']).all() and np.array_equal(s['warm1'], s['warm2']) and (a['warm1'] == a['warm2']).all() else 1)\""
"$fastcal" -q build --layout small --small-rings 1 --temperatures-c 10,20 --threads 2 --warm-start "$work/cold.h5" --out "$work/bad.h5" 2>"$work/err"
check "another temperature list is refused with both identities" \
  "[ $? -ne 0 ] && grep -q 'warm-start .*cold.h5: its layout and temperature list (layout sha256 .*19 apexes x 4 temperatures) differ from this build.s (layout sha256 .*19 apexes x 2 temperatures)' '$work/err' && [ ! -e '$work/bad.h5' ]"
# Two shards of the warm build (each computes the shared top levels and keeps their
# states itself), merged: the unsharded warm table bit for bit.
"$fastcal" -q build $patch --threads 2 --warm-start "$work/cold.h5" --shard 1/2 --out "$work/ws1.h5" &&
  "$fastcal" -q build $patch --threads 1 --warm-start "$work/cold.h5" --shard 2/2 --out "$work/ws2.h5" &&
  "$fastcal" -q merge --db "$work/ws1.h5" --db "$work/ws2.h5" --out "$work/wmerged.h5"
check "two warm shards merged equal the unsharded warm build bit for bit" \
  "[ $? -eq 0 ] && '$py' '$src/scripts/compare_databases.py' '$work/warm2.h5' '$work/wmerged.h5'"
# kill -9 in the middle of the warm build, then resume: the same table bit for bit.
"$fastcal" -q build $patch --threads 2 --warm-start "$work/cold.h5" --out "$work/k.h5" & pid=$!
for i in $(seq 1 1200); do
  if [ -e "$work/k.h5.journal" ] && [ "$(stat -c %s "$work/k.h5.journal")" -gt 100000 ]; then break; fi; sleep 0.05
done
kill -9 $pid; wait $pid 2>/dev/null
check "the killed warm build left its journal" "[ -e '$work/k.h5.journal' ]"
"$fastcal" -q build $patch --threads 2 --warm-start "$work/warm1.h5" --out "$work/k.h5" --resume --overwrite 2>"$work/err"
check "a resume with another old database is refused (warm_start in the identity)" \
  "[ $? -ne 0 ] && grep -q 'refusing to resume' '$work/err' && grep -q 'warm_start' '$work/err'"
"$fastcal" -q build $patch --threads 1 --warm-start "$work/cold.h5" --out "$work/k.h5" --resume --overwrite
check "the resumed warm build completes and equals the uninterrupted one bit for bit" \
  "[ $? -eq 0 ] && [ ! -e '$work/k.h5.journal' ] && '$py' '$src/scripts/compare_databases.py' '$work/warm2.h5' '$work/k.h5'"
# fastcal diff: cold against warm, nothing but rounding; the maps are written.
"$fastcal" -q diff "$work/cold.h5" "$work/warm2.h5" --out-dir "$work/d" --python "$py"
check "diff: 76 entries compared, largest change below 1e-7 m, no status change, PNG maps" "[ $? -eq 0 ] && [ -s '$work/d/cap.png' ] && [ -s '$work/d/net.png' ] && '$py' -c \"
import json, sys; j = json.load(open('$work/d/diff.json')); e = j['entries']
h = j['header_differences']
sys.exit(0 if e['compared'] == 76 and j['stroke_change_m']['max'] < 1e-7 and e['became_failed'] == 0 and e['became_unsafe'] == 0
  and len(h) == 1 and h[0].startswith('build_options:') and 'warm_start_sha256' in h[0] else 1)\""
"$fastcal" -q build --layout small --small-rings 1 --temperatures-c 10,20 --threads 2 --out "$work/two.h5" >/dev/null 2>&1
"$fastcal" -q diff "$work/cold.h5" "$work/two.h5" --out-dir "$work/d2" --no-plot 2>"$work/err"
check "diff refuses databases of other temperature lists" "[ $? -ne 0 ] && grep -q 'different layouts or temperature lists' '$work/err'"
exit $fail
