#!/usr/bin/env bash
# End-to-end database build on a small layout: the file opens in h5py with the
# documented layout; the table is identical whatever the thread count, after a
# kill -9 and --resume, and for two shards merged; bad input is refused.
# Usage: cli_build_test.sh FASTCAL PYTHON SOURCE_DIR
set -u
fastcal=$1 py=$2 src=$3
. "$(dirname "$0")/cli_lib.sh"
cd "$work"
# Four temperatures: each chain's third and fourth entries start from the linear and the
# quadratic extrapolation of the entries before (calib/chain_predictor.h), so the
# thread-count, shard and resume identities below cover the temperature predictor.
small=(--layout small --small-rings 1 --small-zenith-deg 12 --temperatures-c 10:5:25)

"$fastcal" -q build "${small[@]}" --threads 2 --out a.h5
check "build with 2 threads exits 0" "[ $? -eq 0 ] && [ -s a.h5 ] && [ ! -e a.h5.journal ]"
check "the database opens in h5py with the documented layout" "'$py' - <<'PY'
import h5py, numpy as np, sys
f = h5py.File('a.h5', 'r')
assert f.attrs['format'] in (b'fastcal-database', 'fastcal-database'), f.attrs['format']
assert int(f.attrs['format_version']) == 3 and int(f.attrs['complete']) == 1
s = f['strokes_m']; nt, npnt, na = s.shape
assert na == 2226 and nt == 4 and npnt == f['layout/azimuth_deg'].shape[0] == f['layout/zenith_deg'].shape[0]
assert f['layout/topology'].shape[1] == 6 and f['layout/temperatures_c'][:].tolist() == [10.0, 15.0, 20.0, 25.0]
assert s.chunks[0] == 1 and s.chunks[2] == 2226 and s.compression is None and s.fletcher32 and s.attrs['units'] in (b'm', 'm')
assert f['entries/actuator_status'].compression == 'gzip'
assert (f['entries/status'][:] == 1).all() and np.isfinite(s[:]).all()
assert f['base/s0_m'].shape == (2226,) and f['base/actuator_ids'][0] in (b'A0', 'A0')
assert abs(np.abs(s[:] - f['base/s0_m'][:]).max()) < 0.7
assert (f['entries/max_shape_error_m'][:] <= 1e-6).all()
assert len(f['provenance'].attrs['model_text']) > 100
print('h5py: strokes', s.shape, 'ok')
PY"
command -v h5dump >/dev/null && check "h5dump reads the header" "h5dump -H a.h5 | grep -q strokes_m"

# The stroke table's compression: a merge (of one input) rewrites it deflated, h5repack
# either way; every variant holds the same table and gives the same queries.
"$fastcal" -q merge a.h5 --out z.h5 --strokes-deflate 4
check "merge --strokes-deflate 4 writes a deflated table, the same bit for bit" \
  "'$py' -c \"import h5py,sys; s=h5py.File('z.h5','r')['strokes_m']; sys.exit(not (s.compression == 'gzip' and s.compression_opts == 4 and s.shuffle))\" && '$py' '$src/scripts/compare_databases.py' a.h5 z.h5 >/dev/null"
"$fastcal" -q merge a.h5 --out bad_level.h5 --strokes-deflate 12 2>err.txt; rc=$?
check "a deflate level outside 0..9 is refused" "[ $rc -ne 0 ] && [ ! -e bad_level.h5 ]"
# An apex inside triangle 0 (the mean of its vertices), between the temperatures.
read az ze < <("$py" -c "
import h5py, numpy as np
f = h5py.File('a.h5', 'r'); s = -f['layout/direction'][:][f['layout/topology'][0][:3]].mean(axis=0); s /= np.linalg.norm(s)
print(np.degrees(np.arctan2(s[1], s[0])) % 360, np.degrees(np.arccos(s[2])))")
q=(--azimuth-deg "$az" --zenith-deg "$ze" --temperature-c 13.3)
"$fastcal" -q query --db a.h5 "${q[@]}" > qa.csv
"$fastcal" -q query --db z.h5 "${q[@]}" > qz.csv
check "the deflated database gives the same query" "[ -s qa.csv ] && cmp -s qa.csv qz.csv"
if command -v h5repack >/dev/null; then
  h5repack -f /strokes_m:SHUF -f /strokes_m:GZIP=4 a.h5 r4.h5 && h5repack -f /strokes_m:NONE r4.h5 r0.h5
  "$fastcal" -q query --db r4.h5 "${q[@]}" > q4.csv
  "$fastcal" -q query --db r0.h5 "${q[@]}" > q0.csv
  check "h5repack to deflate and back: the same table and the same query" \
    "'$py' '$src/scripts/compare_databases.py' a.h5 r4.h5 >/dev/null && '$py' '$src/scripts/compare_databases.py' a.h5 r0.h5 >/dev/null && [ -s q4.csv ] && cmp -s qa.csv q4.csv && cmp -s qa.csv q0.csv"
fi

"$fastcal" -q build "${small[@]}" --threads 1 --out b.h5
check "1 thread gives the same table bit for bit" "'$py' '$src/scripts/compare_databases.py' a.h5 b.h5"

"$fastcal" -q build "${small[@]}" --shard 1/2 --out s1.h5 && "$fastcal" -q build "${small[@]}" --shard 2/2 --out s2.h5
check "two shards build" "[ -s s1.h5 ] && [ -s s2.h5 ]"
"$fastcal" -q merge s1.h5 s2.h5 --out merged.h5
check "two shards merged equal one build bit for bit" "'$py' '$src/scripts/compare_databases.py' a.h5 merged.h5"

# kill -9 in the middle, then resume.
"$fastcal" -q build "${small[@]}" --threads 2 --out k.h5 & pid=$!
for i in $(seq 1 600); do
  if [ -e k.h5.journal ] && [ "$(stat -c %s k.h5.journal)" -gt 100000 ]; then break; fi; sleep 0.1
done
kill -9 $pid; wait $pid 2>/dev/null
check "the killed build left its journal" "[ -e k.h5.journal ]"
"$fastcal" -q build "${small[@]}" --threads 2 --out k.h5 2>err.txt; rc=$?
check "a new build refuses to clobber the journal" "[ $rc -ne 0 ] && grep -q 'continue it with --resume' err.txt"
"$fastcal" -q build "${small[@]}" --threads 2 --out k.h5 --resume --overwrite 2>err.txt
check "resume completes" "[ $? -eq 0 ] && [ ! -e k.h5.journal ]"
check "the resumed build equals the uninterrupted one bit for bit" "'$py' '$src/scripts/compare_databases.py' a.h5 k.h5"

# A journal of another model is refused.
sed 's/value = 100.0, unit = "kg"/value = 101.0, unit = "kg"/' "$src/models/fast/model.toml" > other.toml
sed -i "s|= \"nodes.csv\"|= \"$src/models/fast/nodes.csv\"|; s|= \"actuators.csv\"|= \"$src/models/fast/actuators.csv\"|; s|= \"panels.csv\"|= \"$src/models/fast/panels.csv\"|" other.toml
"$fastcal" -q build "${small[@]}" --out o.h5 & pid=$!
for i in $(seq 1 600); do [ -e o.h5.journal ] && [ "$(stat -c %s o.h5.journal)" -gt 1000 ] && break; sleep 0.1; done
kill -9 $pid; wait $pid 2>/dev/null
"$fastcal" -q build "${small[@]}" --model other.toml --out o.h5 --resume 2>err.txt; rc=$?
check "resuming with another model is refused" "[ $rc -ne 0 ] && grep -q 'refusing to resume' err.txt"

# The one rule of a temperature list (database/temperature_list.h): strictly increasing,
# within the model's range; uniform spacing is not required (the spline takes any knots).
"$fastcal" -q build --layout small --temperatures-c 10,20,15 --out x.h5 2>err.txt; rc=$?
check "a decreasing temperature list is refused" "[ $rc -ne 0 ] && grep -q 'strictly increasing' err.txt && [ ! -e x.h5 ]"
"$fastcal" -q build --layout small --temperatures-c 10,20,60 --out x.h5 2>err.txt; rc=$?
check "a temperature outside the model's range is refused" "[ $rc -ne 0 ] && grep -q \"outside the model's temperature range\" err.txt && [ ! -e x.h5 ]"
"$fastcal" -q build "${small[@]}" --out /nonexistent/x.h5 2>err.txt; rc=$?
check "an unwritable path is a clear error" "[ $rc -ne 0 ] && grep -q '/nonexistent/x.h5' err.txt"
"$fastcal" -q build "${small[@]}" --out a.h5 2>err.txt; rc=$?
check "an existing database is not overwritten by default" "[ $rc -ne 0 ] && grep -q 'overwrite' err.txt"
# A full disk: a 1 MB tmpfs holds the journal but not the database.
mkdir -p tiny
if mount -t tmpfs -o size=1m tmpfs tiny 2>/dev/null; then
  "$fastcal" -q build "${small[@]}" --out tiny/x.h5 2>err.txt; rc=$?
  check "a full disk is a clear error that keeps the journal" "[ $rc -ne 0 ] && grep -q 'disk full' err.txt && grep -q 'resume' err.txt && [ -s tiny/x.h5.journal ] && [ ! -e tiny/x.h5 ]"
  umount tiny
else
  echo "note - cannot mount a tmpfs here (not root?): the full-disk case is not exercised"
fi
echo garbage > bad.h5
"$fastcal" info bad.h5 2>err.txt; rc=$?
check "a corrupt database is a clear error" "[ $rc -ne 0 ] && grep -q 'not an HDF5 file' err.txt"
"$fastcal" info a.h5 > info.txt
check "info prints counts and completeness" "grep -q '38 converged, 0 failed, 0 pending' info.txt || grep -q 'converged, 0 failed, 0 pending' info.txt"
cat info.txt
exit $fail
