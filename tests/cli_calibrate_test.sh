#!/usr/bin/env bash
# End-to-end: `fastcal calibrate` writes strokes and a report; bad input gives a
# clear error and writes nothing. Usage: cli_calibrate_test.sh FASTCAL PYTHON
set -u
fastcal=$1 py=$2
. "$(dirname "$0")/cli_lib.sh"
run_bad() {  # name, expected message, args...
  local name=$1 msg=$2; shift 2
  "$fastcal" -q calibrate "$@" --out "$work/bad.csv" --report "$work/bad.json" 2>"$work/err"; local rc=$?
  check "$name" "[ $rc -ne 0 ] && grep -q -- \"$msg\" '$work/err' && [ ! -e '$work/bad.csv' ] && [ ! -e '$work/bad.json' ]"
}

"$fastcal" -q calibrate --azimuth-deg 30 --zenith-deg 12 --temperature-c 5 --out "$work/s.csv" --report "$work/r.json"
check "calibrate exits 0" "[ $? -eq 0 ]"
check "strokes for 2226 actuators" "[ \$(wc -l < '$work/s.csv') -eq 2227 ] && head -1 '$work/s.csv' | grep -q '^id,stroke_m$'"
check "report says converged and safe, shape within 1e-6 m" "'$py' -c \"
import json,sys; r=json.load(open('$work/r.json'))['report']
sys.exit(0 if r['converged'] and r['safe'] and r['max_shape_error_m'] <= 1e-6 and r['verification_max_diff_m'] <= 1e-6 else 1)\""
# The strokes reproduce the shape in an independent solve through the program.
"$fastcal" -q solve --strokes "$work/s.csv" --temperature-c 5 --out "$work/solve.json"
check "solve with the calibrated strokes converges" "[ $? -eq 0 ]"

run_bad "zenith above 40 deg" "zenith-deg 41 is outside" --zenith-deg 41
run_bad "negative zenith" "zenith-deg -1 is outside" --zenith-deg -1
run_bad "non-finite azimuth" "azimuth-deg must be a finite number" --azimuth-deg nan
run_bad "temperature outside the model range" "outside the model's range" --temperature-c 80
run_bad "unknown convention" "convention 'gbt' is unknown" --convention gbt
exit $fail
