#!/usr/bin/env bash
# End-to-end through files (issue 16): the twin writes a survey (docs/measurements.md),
# `fastcal site-calibrate --measurements` turns it into the next strokes, and the loop
# reaches epsilon on the base sphere; bad inputs are clear errors naming the file.
# Usage: cli_measurements_test.sh FASTCAL PYTHON
set -u
fastcal=$1 py=$2
. "$(dirname "$0")/cli_lib.sh"
export OPENBLAS_NUM_THREADS=1

"$fastcal" -q formfind --out "$work/base.json" --strokes-out "$work/s0.csv"
check "formfind writes S0" "[ $? -eq 0 ] && [ \$(wc -l < '$work/s0.csv') -eq 2227 ]"
"$fastcal" -q twin-survey --seed 4 --strokes "$work/s0.csv" --base-sphere --temperature-c 20 --repeats 3 --out "$work/r1.csv"
check "twin-survey writes a survey with 2226 node and 112 reference targets" \
  "[ $? -eq 0 ] && [ \$(grep -c '^node,' '$work/r1.csv') -eq 2226 ] && [ \$(grep -c '^reference,' '$work/r1.csv') -eq 112 ]"
"$fastcal" -q site-calibrate --measurements "$work/r1.csv" --strokes "$work/s0.csv" --out "$work/s1.csv" --report "$work/r1.json"
check "round 1: above epsilon, next strokes written, frame residuals at the noise" "[ $? -eq 0 ] && '$py' -c \"
import json,sys; j=json.load(open('$work/r1.json')); r=j['round']; f=j['frame']
sys.exit(0 if not r['converged'] and r['measured_rms_m'] > 5e-3 and r['measured']==2226 and r['not_measured']==[]
  and f['references']==112 and 0.7e-3 < f['residual_rms_m'] < 1.3e-3 else 1)\""
"$fastcal" -q twin-survey --seed 4 --strokes "$work/s1.csv" --base-sphere --temperature-c 20 --repeats 3 --out "$work/r2.csv"
"$fastcal" -q site-calibrate --measurements "$work/r2.csv" --strokes "$work/s1.csv" --out "$work/s2.csv" --report "$work/r2.json"
check "round 2: below 2 mm, the commanded strokes recorded" "[ $? -eq 0 ] && cmp -s '$work/s1.csv' '$work/s2.csv' && '$py' -c \"
import json,sys; r=json.load(open('$work/r2.json'))['round']
sys.exit(0 if r['converged'] and r['measured_rms_m'] < 2e-3 else 1)\""

# The model update on the two surveys (one Ceres iteration, no covariance: ~40 s): a
# complete model folder with its provenance, which the model loader accepts.
"$fastcal" -q update-model --measurements "$work/r1.csv" "$work/r2.csv" --out "$work/upd" --update-iterations 1 --robust-rounds 1 \
  --threads 2 --no-covariance
check "update-model --measurements writes a model folder with [update] provenance" "[ $? -eq 0 ] && '$py' -c \"
import sys, tomllib, hashlib
u = tomllib.load(open('$work/upd/model.toml','rb'))['update']
h = [hashlib.sha256(open('$work/'+s['file'],'rb').read()).hexdigest() == s['sha256'] for s in u['surveys']]
rows = open('$work/upd/down_length_corrections.csv').read().splitlines()
sys.exit(0 if all(h) and len(h) == 2 and len(u['parent_sha256']) == 64 and 0.9 < u['ea_scale'] < 1.1
  and 'Ceres Solver Report' in u['ceres_summary'] and 'sum' in u['non_identifiable'] and len(rows) == 2227 else 1)\""
"$fastcal" -q model-info --model "$work/upd/model.toml" > "$work/info.txt"
check "the updated model loads" "[ $? -eq 0 ]"
"$fastcal" -q update-model --measurements "$work/r2.csv" --out "$work/upd2" --model "$work/upd/model.toml" 2>"$work/err"
check "an updated model is not updated again (its parent must be)" "[ $? -ne 0 ] && grep -q 'is itself an updated model' '$work/err'"

# Errors.
"$fastcal" -q site-calibrate --measurements "$work/r2.csv" --strokes "$work/s0.csv" --out "$work/x.csv" --report "$work/x.json" 2>"$work/err"
check "a survey of other strokes is refused (hash)" "[ $? -ne 0 ] && grep -q 'r2.csv: line 5: strokes_sha256 .* does not match the commanded strokes file' '$work/err' && [ ! -e '$work/x.csv' ]"
"$fastcal" -q site-calibrate --measurements "$work/r2.csv" --out "$work/x.csv" 2>"$work/err"
check "--measurements without --strokes is refused" "[ $? -ne 0 ] && grep -q 'needs --strokes' '$work/err'"
sed '8s/^node,[^,]*,/node,NOPE,/' "$work/r1.csv" > "$work/bad.csv"
"$fastcal" -q site-calibrate --measurements "$work/bad.csv" --strokes "$work/s0.csv" --out "$work/x.csv" 2>"$work/err"
check "an unknown node id is refused with file and line" "[ $? -ne 0 ] && grep -q \"bad.csv: line 8: unknown node id 'NOPE'\" '$work/err'"
"$fastcal" -q twin-survey --seed 4 --strokes "$work/s0.csv" --base-sphere --temperature-c 99 --out "$work/x.csv" 2>"$work/err"
check "twin-survey refuses a temperature outside the model's range" "[ $? -ne 0 ] && grep -q 'temperature-c' '$work/err'"
exit $fail
