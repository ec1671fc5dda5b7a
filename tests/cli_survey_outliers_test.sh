#!/usr/bin/env bash
# An outlier-laden survey (issue 16): three surveys of the base sphere on the twin (two
# stroke sets, two temperatures), each of the net's 150 central node targets; in the
# second, three targets moved 30 mm radially outward (blunders). The robust update
# (Huber, k = 3 sigma, 3 reweighted rounds of 3 Ceres iterations: usable at the iteration
# limit, the command refuses an unusable one) lists them: each blunder beyond 20 sigma
# with a weight below 0.15; the only other rows listed are the same nodes in the clean
# surveys (one correction per node: the blunder pulls it off their rows too); no clean
# node is listed, and the clean surveys fit to their noise. Usage: cli_survey_outliers_test.sh FASTCAL PYTHON
set -u
fastcal=$1 py=$2
. "$(dirname "$0")/cli_lib.sh"
export OPENBLAS_NUM_THREADS=1
cd "$work" || exit 1
"$fastcal" -q formfind --out base.json --strokes-out s0.csv
"$fastcal" -q twin-survey --seed 4 --strokes s0.csv --base-sphere --temperature-c 20 --repeats 3 --out full1.csv
"$fastcal" -q site-calibrate --measurements full1.csv --strokes s0.csv --out s1.csv --report r1.json
"$fastcal" -q twin-survey --seed 4 --strokes s1.csv --base-sphere --temperature-c 20 --repeats 3 --out full2.csv
"$fastcal" -q twin-survey --seed 4 --strokes s1.csv --base-sphere --temperature-c 0 --repeats 3 --out full3.csv
check "three twin surveys written" "[ -s full1.csv ] && [ -s full2.csv ] && [ -s full3.csv ]"
# The first 150 node rows (the central cap) and every reference row; blunders at node
# rows 40, 80 and 120 of the second survey.
"$py" - <<'PY' > blunders.txt
import math
def subset(src, dst, blunder_rows=(), dr=0.0):
    out, k, moved = [], 0, []
    for line in open(src):
        c = line.rstrip('\n').split(',')
        if c[0] == 'node':
            k += 1
            if k > 150: continue
            if k in blunder_rows:
                x = [float(v) for v in c[2:5]]; r = math.sqrt(sum(v * v for v in x))
                c[2:5] = ['%.17g' % (v * (1 + dr / r)) for v in x]
                moved.append(c[1])
        out.append(','.join(c) + '\n')
    open(dst, 'w').write(''.join(out))
    return moved
subset('full1.csv', 'a.csv')
print(','.join(subset('full2.csv', 'b.csv', (40, 80, 120), 0.030)))
subset('full3.csv', 'c.csv')
PY
"$fastcal" -q update-model --measurements a.csv b.csv c.csv --out upd --update-iterations 3 --robust-rounds 3 --threads 2 --no-covariance
check "the update on the outlier-laden surveys runs and writes its model folder" "[ $? -eq 0 ] && [ -s upd/model.toml ] && [ -s upd/outliers.csv ]"
check "the blunders are listed (beyond 20 sigma, weight < 0.15), no clean node is, the estimate usable" "'$py' - <<'PY'
import csv, sys, tomllib
bad = set(open('blunders.txt').read().split()[0].split(','))
rows = list(csv.DictReader(open('upd/outliers.csv')))
u = tomllib.load(open('upd/model.toml', 'rb'))['update']
listed = {(r['survey'], r['node']): r for r in rows}
ok = len(bad) == 3 and all(('b.csv', n) in listed for n in bad)
ok = ok and all(abs(float(listed[('b.csv', n)]['residual_sigma'])) > 20 and float(listed[('b.csv', n)]['weight']) < 0.15 for n in bad)
ok = ok and all(r['node'] in bad for r in rows)
ok = ok and u['outliers'] == len(rows)
# The clean surveys fit at their noise (0.58 mm per coordinate): a least-squares fit
# without the robust loss moves each blunder's correction by ~10 mm, 1.4 mm RMS on them.
rms = {s['file']: s['final_residual_rms_m'] for s in u['surveys']}
ok = ok and rms['a.csv'] < 0.8e-3 and rms['c.csv'] < 0.8e-3
print('final residual RMS per survey [mm]:', {k: round(v * 1e3, 3) for k, v in rms.items()})
print('outliers listed:', [(r['survey'], r['node'], r['residual_sigma'], r['weight']) for r in rows])
sys.exit(0 if ok else 1)
PY"
exit $fail
