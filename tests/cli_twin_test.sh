#!/usr/bin/env bash
# End-to-end: `fastcal twin`, `fastcal site-calibrate`, `fastcal update-model` and
# `fastcal twin-study --skip-update` on the bundled model; the seeded pipeline is reproducible bit for bit;
# bad input gives a clear error. Usage: cli_twin_test.sh FASTCAL PYTHON
set -u
fastcal=$1 py=$2
. "$(dirname "$0")/cli_lib.sh"
export OPENBLAS_NUM_THREADS=1

"$fastcal" -q twin --seed 4 --out-dir "$work/t"
check "twin exits 0 and writes 2226 truths" "[ $? -eq 0 ] && [ \$(wc -l < '$work/t/twin_truth.csv') -eq 2227 ]"
check "twin.json has the deviations in range" "'$py' -c \"
import json,sys; j=json.load(open('$work/t/twin.json'))
d=j['down_length_error_m']; e=j['cable_modulus_gpa']
sys.exit(0 if abs(d['min'])<=0.02 and d['max']<=0.02 and d['rms']>0.009 and 180<=e['min'] and e['max']<=200 else 1)\""

"$fastcal" -q site-calibrate --seed 4 --base-sphere --temperature-c 20 --out "$work/b.csv" --report "$work/b.json"
check "base-sphere site calibration reaches 2 mm" "[ $? -eq 0 ] && '$py' -c \"
import json,sys; b=json.load(open('$work/b.json'))['base_sphere']
sys.exit(0 if b['converged'] and b['measured_rms_m'][-1] < 2e-3 and b['measured_rms_m'][0] > 5e-3 else 1)\""
"$fastcal" -q site-calibrate --seed 4 --zenith-deg 41 --out "$work/x.csv" --report "$work/x.json" 2>"$work/err"
check "zenith above 40 deg is refused" "[ $? -ne 0 ] && grep -q 'zenith-deg 41 is outside' '$work/err'"
printf '[twin]\nformat_version = 1\n' > "$work/bad.toml"
"$fastcal" -q twin --twin "$work/bad.toml" --out-dir "$work/bad" 2>"$work/err"
check "a twin file without its values is refused, naming the key" "[ $? -ne 0 ] && grep -q 'main_cable.length_error_half_width: missing' '$work/err'"

"$fastcal" -q twin-study --seed 4 --extra-state 10,20 --out-dir "$work/bad" 2>"$work/err"
check "a malformed --extra-state is refused before any work" "[ $? -ne 0 ] && grep -q \"extra-state '10,20': need azimuth_deg\" '$work/err' && [ ! -e '$work/bad/study.json' ]"
"$fastcal" -q twin-study --seed 4 --temperatures-c 0,x --out-dir "$work/bad" 2>"$work/err"
check "a bad temperature list is refused" "[ $? -ne 0 ] && grep -q \"temperatures-c: 'x' is not a finite number\" '$work/err'"
"$fastcal" -q twin-study --seed 4 --patch-rings 5 --out-dir "$work/bad5" 2>"$work/err"
check "a patch of 5 rings is refused before any work" "[ $? -ne 0 ] && grep -q 'patch-rings 5 is outside 1..4' '$work/err' && [ ! -e '$work/bad5' ]"

# The model update on its own (one Ceres iteration from the base sphere alone: ~15 s).
"$fastcal" -q update-model --seed 4 --update-iterations 1 --threads 1 --out-dir "$work/u"
check "update-model exits 0 and writes its report and 2226 corrections" \
  "[ $? -eq 0 ] && [ \$(wc -l < '$work/u/update_down_cables.csv') -eq 2227 ] && [ -s '$work/u/update.json' ]"
check "update-model: one iteration cuts the down-cable length error below a quarter of the twin's" "'$py' -c \"
import json,sys; u=json.load(open('$work/u/update.json'))['update']
sys.exit(0 if u['states'] == 1 and u['down_error_rms_m'] < 0.25 * u['down_truth_rms_m'] and u['final_rms_m'] < u['initial_rms_m'] else 1)\""
"$fastcal" -q update-model --seed 4 --state 10,45,20 --out-dir "$work/ubad" 2>"$work/err"
check "update-model refuses a zenith above 40 deg before any work" "[ $? -ne 0 ] && grep -q \"state '10,45,20': need azimuth_deg\" '$work/err' && [ ! -e '$work/ubad' ]"

for r in 1 2; do
  "$fastcal" -q twin-study --seed 4 --skip-update --out-dir "$work/s$r"
  check "twin-study (section 4) run $r exits 0" "[ $? -eq 0 ]"
done
check "the seeded section 4 is reproducible bit for bit" \
  "cmp -s '$work/s1/section4_nodes.csv' '$work/s2/section4_nodes.csv' && cmp -s '$work/s1/section4_paraboloids.csv' '$work/s2/section4_paraboloids.csv'"
check "section 4: base < 2 mm, six paraboloids < 3 mm, open loop < 5 mm (measured)" "'$py' -c \"
import json,sys; s=json.load(open('$work/s1/study.json'))['section4']
ok = s['base_sphere']['measured_rms_m'] < 2e-3 and len(s['paraboloids']) == 6 and all(p['measured_rms_m'] < 3e-3 for p in s['paraboloids'])
sys.exit(0 if ok and s['open_loop']['measured_rms_m'] < 5e-3 else 1)\""
exit $fail
