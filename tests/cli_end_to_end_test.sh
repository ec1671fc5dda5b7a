#!/usr/bin/env bash
# Issue 16 end to end on the twin THROUGH FILES ONLY, against the in-memory path of
# `twin-study` in the same run (docs/digital-twin.md, section 5; docs/measurements.md):
#   fastcal twin                    the twin's truth (twin.json: as-built sha256)
#   fastcal twin-study --surveys-dir   section 4 and the model update in memory, its end to
#                                   end in memory (the reference figure), and the update's
#                                   seven states written as survey files
#   fastcal update-model --measurements   the surveys -> an updated model folder
#   fastcal build                   the nominal patch database
#   fastcal build --warm-start      the patch database of the updated model, warm-started
#                                   from the nominal one
#   fastcal diff                    what changed
#   fastcal twin-open-loop          the regenerated database's strokes on the twin: the true
#                                   aperture RMS, which must equal twin-study's in-memory
#                                   figure (to 1e-9 m per sample, so to every digit printed);
#                                   and the nominal database + the site base sphere equals
#                                   twin-study's nominal arm.
# Reduced so that it runs in bounded time: 1 Ceres iteration, 2 temperatures, 4 samples
# (the full-size figures: docs/digital-twin.md). Usage: cli_end_to_end_test.sh FASTCAL PYTHON
set -u
fastcal=$1 py=$2
. "$(dirname "$0")/cli_lib.sh"
export OPENBLAS_NUM_THREADS=1
temps="--temperatures-c 10,20"
# twin-study's patch (studies::EndToEndOptions): mesh::SmallLayout around (269.29, 26.41), edge 12.4 m, one ring
patch="--layout small --small-azimuth-deg 269.29 --small-zenith-deg 26.41 --small-edge-m 12.4 --small-rings 1"
n=4
cd "$work" || exit 1
"$fastcal" -q twin --seed 1 --out-dir twin
check "twin: the truth written" "[ $? -eq 0 ] && [ -s twin/twin.json ] && [ -s twin/twin_truth.csv ]"
"$fastcal" -q twin-study --seed 1 --update-iterations 1 --samples $n $temps --threads 2 --surveys-dir surveys --out-dir study
check "twin-study (in memory) with the update's states written as surveys" \
  "[ $? -eq 0 ] && [ -s study/study.json ] && [ \$(wc -l < surveys/surveys.txt) -eq 7 ]"
"$fastcal" -q update-model --measurements $(sed 's|^|surveys/|' surveys/surveys.txt) --out model --update-iterations 1 \
  --robust-rounds 1 --no-covariance --threads 2
check "update-model on the seven survey files writes a model folder" "[ $? -eq 0 ] && [ -s model/model.toml ] && [ -s model/down_length_corrections.csv ]"
"$fastcal" -q build $patch $temps --threads 2 --out nominal.h5
check "the nominal patch database" "[ $? -eq 0 ]"
"$fastcal" -q build $patch $temps --threads 2 --model model/model.toml --warm-start nominal.h5 --out regen.h5
check "the updated model's patch database, warm-started from the nominal one" "[ $? -eq 0 ]"
check "the patch databases through files: the nominal one equals twin-study's bit for bit, the regenerated one its updated one to 1e-7 m" "'$py' -c \"
import sys, h5py, numpy as np
t = lambda p: (h5py.File(p, 'r')['strokes_m'][()], h5py.File(p, 'r')['entries/actuator_status'][()])
a, b, c, d = t('nominal.h5'), t('study/patch_nominal.h5'), t('regen.h5'), t('study/patch_updated.h5')
print('regenerated - in-memory updated: largest', np.abs(c[0] - d[0]).max(), 'm')
sys.exit(0 if np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]) and np.abs(c[0] - d[0]).max() < 1e-7 and np.array_equal(c[1], d[1]) else 1)\""
"$fastcal" -q diff nominal.h5 regen.h5 --out-dir diff --no-plot
check "diff: every entry compared, the model changed, strokes by millimetres, no status lost" "[ $? -eq 0 ] && '$py' -c \"
import json, sys; j = json.load(open('diff/diff.json')); e = j['entries']; c = j['stroke_change_m']
print('diff: compared', e['compared'], 'stroke change RMS', c['rms'], 'max', c['max'], 'm')
sys.exit(0 if e['compared'] == 38 and e['became_failed'] == 0 and 1e-4 < c['rms'] < 0.05
  and any(h.startswith('model_sha256') for h in j['header_differences']) else 1)\""
"$fastcal" -q twin-open-loop --seed 1 --db regen.h5 --samples $n --out open_loop.json
check "twin-open-loop on the regenerated database" "[ $? -eq 0 ] && [ -s open_loop.json ]"
"$fastcal" -q twin-open-loop --seed 1 --db nominal.h5 --site-base-strokes surveys/state_0_strokes.csv --samples $n --out open_loop_nominal.json
check "twin-open-loop on the nominal database with the site base sphere" "[ $? -eq 0 ] && [ -s open_loop_nominal.json ]"
check "through files = in memory: the same samples, the same true RMS per sample (1e-9 m), the same printed means" "'$py' -c \"
import csv, json, sys
s = json.load(open('study/study.json')); e = s['end_to_end']
rows = list(csv.DictReader(open('study/end_to_end.csv')))
ok = True
for name, key, col in (('open_loop.json', 'mean_rms_updated_m', 'rms_updated_m'), ('open_loop_nominal.json', 'mean_rms_nominal_m', 'rms_nominal_m')):
  o = json.load(open(name))
  print(name, 'mean %.6f mm' % (o['true_rms_m']['mean'] * 1e3), '| twin-study', key, '%.6f mm' % (e[key] * 1e3))
  ok &= o['format'] == 'fastcal-twin-open-loop' and o['format_version'] == 1 and len(o['samples']) == $n == len(rows)
  ok &= o['twin']['as_built_sha256'] == json.load(open('twin/twin.json'))['as_built_sha256']
  ok &= abs(o['true_rms_m']['mean'] - e[key]) < 1e-9 and '%.2f' % (o['true_rms_m']['mean'] * 1e3) == '%.2f' % (e[key] * 1e3)
  for q, r in zip(o['samples'], rows):
    ok &= abs(q['azimuth_deg'] - float(r['azimuth_deg'])) < 1e-4 and abs(q['zenith_deg'] - float(r['zenith_deg'])) < 1e-4
    ok &= abs(q['temperature_c'] - float(r['temperature_c'])) < 1e-3
    ok &= abs(q['true_rms_m'] - float(r[col])) <= 1e-6 * float(r[col]) + 1e-9
    ok &= 3e-4 < q['true_rms_m'] < 5e-3
sys.exit(0 if ok else 1)\""
exit $fail
