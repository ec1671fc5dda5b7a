#!/usr/bin/env bash
# The command line's conventions and the data contract (issue 13 items 4-5,
# docs/formats.md), end to end on the committed version-2 database
# tests/data/format_v2_small.h5 (19 points, 2 temperatures 0 and 20 degC, 6 actuators;
# no build needed): --db in every command (the old positional spellings still work),
# -q after the subcommand, exit codes 0 / 1 / 3 / 64 (a refused query is 3, an error 1),
# the query's CSV and JSON (actuators in table order, the database identity, refused
# rows with their reason), info --json, format_version in the JSON reports, one
# temperature-list syntax, one --threads default, and the version-3 file `merge` writes
# (dimension scales, units, limits, the interpolation scheme, every status code).
# Usage: cli_contract_test.sh FASTCAL PYTHON SOURCE_DIR
set -u
fastcal=$1 py=$2 src=$3
. "$(dirname "$0")/cli_lib.sh"
export OMP_NUM_THREADS=2
v2=$work/v2.h5
cp "$src/tests/data/format_v2_small.h5" "$v2"
db=$work/v3.h5
q=(--azimuth-deg 30 --zenith-deg 15 --temperature-c 10)

# merge --db writes version 3; -q after the subcommand silences the info log.
"$fastcal" merge --db "$v2" --out "$db" -q >"$work/out" 2>"$work/err"; rc=$?
check "merge --db ... -q exits 0 and logs nothing (-q after the subcommand)" "[ $rc -eq 0 ] && [ ! -s '$work/err' ] && [ -f '$db' ]"
"$fastcal" merge --db "$v2" --out "$work/loud.h5" 2>"$work/err"
check "... while without -q it logs" "grep -q 'merged 1 databases' '$work/err'"
"$fastcal" -q merge "$v2" --out "$work/pos.h5" 2>"$work/err"; rc=$?
check "merge's old positional spelling still works" "[ $rc -eq 0 ] && [ -f '$work/pos.h5' ]"

# The version-3 file: dimension scales, units, limits, interpolation, codes (h5py).
"$py" - "$db" <<'PY' >"$work/h5.txt" 2>&1; rc=$?
import sys
import h5py
f = h5py.File(sys.argv[1], "r")
assert int(f.attrs["format_version"]) == 3
s = f["strokes_m"]
assert [d.label for d in s.dims] == ["temperature", "paraboloid", "actuator"], [d.label for d in s.dims]
assert s.dims[0][0].name == "/layout/temperatures_c" and list(s.dims[0][0][:]) == [0.0, 20.0]
assert {s.dims[1][k].name for k in range(len(s.dims[1]))} == {"/layout/azimuth_deg", "/layout/zenith_deg"}
assert s.dims[2][0].name == "/base/actuator_ids" and s.dims[2][0][0] in (b"N0", "N0")
e = f["entries/shape_rms_m"]
assert [d.label for d in e.dims] == ["temperature", "paraboloid"] and e.dims[0][0].name == "/layout/temperatures_c"
for name in ["base/actuator_ids", "layout/topology", "layout/direction", "entries/status", "entries/safe", "entries/actuator_status"]:
    u = f[name].attrs["units"]
    assert (u.decode() if isinstance(u, bytes) else u) == "1", (name, u)
lim = f["limits"].attrs
assert float(lim["stroke_min_m"]) == -0.6 and float(lim["stroke_max_m"]) == 0.6
ip = f["interpolation"].attrs
assert int(ip["spatial_nodes_per_triangle"]) == 6 and int(ip["temperature_spline_degree"]) == 3
d = f["entries/actuator_status"].attrs["description"]
d = d.decode() if isinstance(d, bytes) else d
assert "5 released for a main cable at the allowable stress" in d, d
assert int(f["base"].attrs["paraboloid_convention_code"]) == 0 and float(f["base"].attrs["focal_length_m"]) > 138
print("h5 ok")
PY
check "the version-3 file has dimension scales, units '1', /limits, /interpolation, status code 5 (h5py)" "[ $rc -eq 0 ] && grep -q 'h5 ok' '$work/h5.txt' || { cat '$work/h5.txt'; false; }"
"$py" "$src/scripts/compare_databases.py" "$v2" "$db" >"$work/cmp.txt" 2>&1
check "the stroke data of the version-3 copy is bit-identical (compare_databases.py)" "[ \$? -eq 0 ]"

# info: --db, the positional alias, --json, a missing --db.
"$fastcal" info --db "$db" >"$work/info.txt"; rc=$?
check "info --db exits 0" "[ $rc -eq 0 ] && grep -q 'fastcal-database v3' '$work/info.txt'"
"$fastcal" info "$db" >"$work/info2.txt"; rc=$?
check "info FILE (the old positional spelling) gives the same" "[ $rc -eq 0 ] && cmp -s '$work/info.txt' '$work/info2.txt'"
"$fastcal" info --db "$db" --json >"$work/info.json"; rc=$?
check "info --json: format, format_version, identity, limits" "[ $rc -eq 0 ] && '$py' -c \"
import json; j = json.load(open('$work/info.json'))
assert j['format'] == 'fastcal-database-info' and j['format_version'] == 1 and j['database_format_version'] == 3
assert j['num_actuators'] == 6 and j['num_paraboloids'] == 19 and j['temperatures_c'] == [0, 20] and j['complete']
assert j['limits']['stroke_min_m'] == -0.6 and j['limits']['down_max_tension_n'] is None
assert len(j['database']['layout_sha256']) == 64 and j['entries']['converged'] == 38
\""
"$fastcal" info 2>"$work/err"; rc=$?
check "info without a database: exit 64 naming --db" "[ $rc -eq 64 ] && grep -q -- '--db' '$work/err'"
"$fastcal" info --db "$db" --no-such-flag 2>"$work/err"; rc=$?
check "an unknown flag: exit 64" "[ $rc -eq 64 ] && grep -q 'no-such-flag' '$work/err'"
"$fastcal" verify --db "$db" >"$work/out"; rc=$?
check "verify --db exits 0" "[ $rc -eq 0 ] && grep -q ': ok' '$work/out'"

# query: exit 0 / 3 / 1, CSV in table order, JSON with identity, batch with reasons.
"$fastcal" -q query --db "$db" "${q[@]}" --out "$work/q.csv"; rc=$?
check "a query inside the layout: exit 0, id,stroke_m in table order" \
  "[ $rc -eq 0 ] && [ \"\$(cut -d, -f1 '$work/q.csv' | tr '\n' ' ')\" = 'id N0 N1 N2 N3 N4 N5 ' ]"
"$fastcal" -q query --db "$db" --azimuth-deg 0 --zenith-deg 60 --temperature-c 10 --out "$work/r.csv" 2>"$work/err"; rc=$?
check "a query outside the cap: exit 3 (refused), the reason on stderr, nothing written" \
  "[ $rc -eq 3 ] && grep -q 'apex outside the calibrated cap' '$work/err' && [ ! -e '$work/r.csv' ]"
"$fastcal" -q query --db "$db" --azimuth-deg 30 --zenith-deg 15 --temperature-c 30 2>"$work/err" >"$work/out"; rc=$?
check "a temperature outside the range: exit 3" "[ $rc -eq 3 ] && grep -q 'temperature outside the database range' '$work/err'"
echo "not a database" >"$work/bad.h5"
"$fastcal" -q query --db "$work/bad.h5" "${q[@]}" 2>"$work/err" >"$work/out"; rc=$?
check "a corrupt database: exit 1 (an error, not a refusal)" "[ $rc -eq 1 ] && grep -q 'bad.h5' '$work/err'"
"$fastcal" -q query "${q[@]}" 2>"$work/err"; rc=$?
check "query without --db: exit 64" "[ $rc -eq 64 ] && grep -q -- '--db' '$work/err'"
printf 'azimuth_deg,zenith_deg,temperature_c\n30,15,10\n0,60,10\n31,15.5,5\n' >"$work/batch.csv"
"$fastcal" -q query --db "$db" --batch "$work/batch.csv" --out "$work/b.csv" 2>"$work/err"; rc=$?
check "a batch with a refused row: exit 3, every row written, the refused one with its reason" \
  "[ $rc -eq 3 ] && [ \$(wc -l <'$work/b.csv') -eq 4 ] && head -1 '$work/b.csv' | grep -q '^azimuth_deg,zenith_deg,temperature_c,status,reason,any_released,any_unsafe,N0,N1,N2,N3,N4,N5$' \
   && sed -n 3p '$work/b.csv' | grep -q '^0,60,10,refused,apex outside the calibrated cap,0,0,nan,nan' && sed -n 2p '$work/b.csv' | grep -q '^30,15,10,ok,,0,0,'"
"$fastcal" -q query --db "$db" "${q[@]}" --format json >"$work/q.json"; rc=$?
check "query JSON: format, format_version, the database identity, strokes by id in table order" "[ $rc -eq 0 ] && '$py' -c \"
import json, csv; j = json.load(open('$work/q.json')); info = json.load(open('$work/info.json'))
assert j['format'] == 'fastcal-query' and j['format_version'] == 1 and j['status'] == 'ok' and j['method'] == 'improved'
assert j['database']['layout_sha256'] == info['database']['layout_sha256'] and j['database']['model_sha256'] == info['database']['model_sha256']
assert list(j['strokes_m']) == ['N0', 'N1', 'N2', 'N3', 'N4', 'N5']
rows = list(csv.DictReader(open('$work/q.csv')))
assert [float(r['stroke_m']) for r in rows] == list(j['strokes_m'].values())
\""
"$fastcal" -q query --db "$db" --batch "$work/batch.csv" --format json >"$work/b.json" 2>/dev/null; rc=$?
check "batch JSON: header, refused count, one result per row" "[ $rc -eq 3 ] && '$py' -c \"
import json; j = json.load(open('$work/b.json'))
assert j['format'] == 'fastcal-query-batch' and j['format_version'] == 1 and j['refused'] == 1 and len(j['results']) == 3
assert j['results'][1]['status'] == 'apex outside the calibrated cap' and 'strokes_m' not in j['results'][1]
\""

# diff: --db OLD --db NEW, the old positional spelling, a report with format_version.
"$fastcal" -q diff --db "$db" --db "$work/pos.h5" --out-dir "$work/d" --no-plot; rc=$?
check "diff --db OLD --db NEW: diff.json with format and format_version" \
  "[ $rc -eq 0 ] && grep -q '\"format\": \"fastcal-diff\"' '$work/d/diff.json' && grep -q '\"format_version\": 1' '$work/d/diff.json'"
"$fastcal" -q diff "$db" "$work/pos.h5" --out-dir "$work/d2" --no-plot; rc=$?
check "diff OLD NEW (old spelling) still works" "[ $rc -eq 0 ] && [ -f '$work/d2/diff.json' ]"
"$fastcal" -q diff --db "$db" --out-dir "$work/d3" --no-plot 2>"$work/err"; rc=$?
check "diff with one --db: exit 64, saying twice" "[ $rc -eq 64 ] && grep -q 'twice' '$work/err'"

# One temperature-list syntax, one --threads default.
"$fastcal" -q build --layout small --temperatures-c 10:5 --out "$work/x.h5" 2>"$work/err"; rc=$?
check "build --temperatures-c 10:5 is refused, naming the syntax" "[ $rc -eq 1 ] && grep -q 'give FIRST:STEP:LAST or a comma list' '$work/err' && [ ! -e '$work/x.h5' ]"
for c in build error-study twin-study update-model; do
  "$fastcal" $c --help >"$work/help.txt"
  check "$c --threads defaults to 0 (all cores)" "grep -- '--threads' '$work/help.txt' | grep -q '0: all cores' && grep -- '--threads' '$work/help.txt' | grep -Eq -- '--threads +[^ ]*=0( |\$)'"
done
"$fastcal" serve --help >"$work/help.txt"
check "serve's HTTP workers are --http-threads (its --threads hidden)" "grep -q -- '--http-threads' '$work/help.txt' && ! grep -q -- ' --threads' '$work/help.txt'"
for c in error-study twin-study; do
  "$fastcal" $c --help >"$work/help.txt"
  check "$c's temperature lists take FIRST:STEP:LAST" "grep -q 'FIRST:STEP:LAST or a comma list' '$work/help.txt'"
done
exit $fail
