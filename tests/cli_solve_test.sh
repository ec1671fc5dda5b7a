#!/usr/bin/env bash
# End-to-end: `fastcal solve` writes a results file whose nodal equilibrium an
# independent script confirms; user errors give a clear message and touch no output.
# Usage: cli_solve_test.sh FASTCAL PYTHON SOURCE_DIR
set -u
fastcal=$1 py=$2 src=$3
. "$(dirname "$0")/cli_lib.sh"

"$fastcal" -q solve --temperature-c -10 --out "$work/cold.json" 2>"$work/err"
check "solve at -10 degC exits 0" "[ $? -eq 0 ]"
check "independent equilibrium check passes" "'$py' '$src/scripts/check_equilibrium.py' '$work/cold.json' --tol-n 1e-4"

"$fastcal" -q formfind --out "$work/base.json" --strokes-out "$work/s0.csv"
check "formfind writes the base state and S0" "[ -s '$work/base.json' ] && [ \$(wc -l < '$work/s0.csv') -eq 2227 ]"
"$fastcal" -q solve --strokes "$work/s0.csv" --out "$work/base_solve.json"
check "solve with S0 from file exits 0" "[ $? -eq 0 ]"

echo previous > "$work/keep.json"
"$fastcal" -q solve --temperature-c nan --out "$work/keep.json" 2>"$work/err"; rc=$?
check "NaN temperature is refused" "[ $rc -ne 0 ] && grep -q 'temperature-c must be a finite number' '$work/err'"
check "... and the existing output is untouched" "[ \"\$(cat '$work/keep.json')\" = previous ]"

"$fastcal" -q solve --temperature-c 90 --out "$work/x.json" 2>"$work/err"; rc=$?
check "temperature outside the model range is refused" "[ $rc -ne 0 ] && grep -q 'outside the model' '$work/err' && [ ! -e '$work/x.json' ]"

sed 's/^B1,.*/B1,0.9/' "$work/s0.csv" > "$work/bad.csv"
"$fastcal" -q solve --strokes "$work/bad.csv" --out "$work/x.json" 2>"$work/err"; rc=$?
check "stroke outside the actuator range names file, line and actuator" "[ $rc -ne 0 ] && grep -q 'bad.csv: line 3: stroke 0.9 m of actuator .B1.' '$work/err'"

"$fastcal" -q solve --out "/nonexistent/dir/x.json" 2>"$work/err"; rc=$?
check "unwritable output path is a clear error" "[ $rc -ne 0 ] && grep -q '/nonexistent/dir/x.json: cannot write' '$work/err'"

"$fastcal" -q model-info --model "$work/nope.toml" 2>"$work/err"; rc=$?
check "missing model file is a clear error" "[ $rc -ne 0 ] && grep -q 'nope.toml: cannot open model file' '$work/err'"

"$fastcal" --help > "$work/help"
check "--help lists the subcommands" "grep -q formfind '$work/help' && grep -q solve '$work/help' && grep -q model-info '$work/help' && grep -q export-ccx '$work/help'"
exit $fail
