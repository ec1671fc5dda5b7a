#!/usr/bin/env bash
# End-to-end, on tiny inputs: the error study's modes beyond the paper.
#  --convergence (with --displaced-sg-experiment, whose standard column must equal the
#    database's improved method) on two edge lengths (12.4 and 6.2 m; one-triangle patch databases of six
#    paraboloids at 10 degC, built by the ordinary build machinery): the smooth part (the
#    actuators far inside the aperture, initial method) converges like h^3, the number of
#    actuators whose aperture membership changes within the triangle halves with h;
#  --map on the 6.2 m patch database with four random apexes: class counts add up,
#    the improved method beats the initial one at every apex;
#  --edge-probe at two actuators: the FE stroke's change across the aperture edge
#    agrees with the target's change there (d along the node's current direction);
#  the plots of both modes; and the mode-specific refusals.
# Usage: cli_error_map_test.sh FASTCAL PYTHON
set -u
fastcal=$1 py=$2
. "$(dirname "$0")/cli_lib.sh"
export OMP_NUM_THREADS=2 OPENBLAS_NUM_THREADS=1

# Refusals, before any work.
"$fastcal" -q error-study --map --convergence --out-dir "$work/bad" 2>"$work/err"
check "--map with --convergence is refused" "[ \$? -ne 0 ] && grep -q 'give one of --map, --convergence and --edge-probe' '$work/err'"
"$fastcal" -q error-study --map --triangle 2 --out-dir "$work/bad" 2>"$work/err"
check "--map with --triangle is refused" "[ \$? -ne 0 ] && grep -q -- '--triangle is for the one-triangle study, not --map' '$work/err'"
"$fastcal" -q error-study --convergence --db "$work/none.h5" --out-dir "$work/bad" 2>"$work/err"
check "--convergence with --db is refused" "[ \$? -ne 0 ] && grep -q 'it takes no --db' '$work/err'"
"$fastcal" -q error-study --convergence --convergence-edges-m 12.4 --no-plot --out-dir "$work/bad" 2>"$work/err"
check "--convergence with one edge length is refused" "[ \$? -ne 0 ] && grep -q 'at least two edge lengths' '$work/err'"
"$fastcal" -q error-study --convergence --convergence-edges-m 12.4,-3 --no-plot --out-dir "$work/bad" 2>"$work/err"
check "a negative edge length is refused" "[ \$? -ne 0 ] && grep -q 'not a positive edge length' '$work/err'"

"$fastcal" -q error-study --convergence --displaced-sg-experiment --convergence-edges-m 12.4,6.2 --threads 2 --out-dir "$work/conv" > "$work/stdout" 2>"$work/stderr"
rc=$?
cat "$work/stdout"
check "--convergence exits 0" "[ $rc -eq 0 ] || { cat '$work/stderr'; false; }"
check "convergence plot written" "[ -s '$work/conv/convergence.png' ] && head -c 8 '$work/conv/convergence.png' | grep -q PNG"
check "smooth part converges like h^3, crossing count halves, total error falls" "'$py' -c \"
import csv,sys
o={(r['class'],r['quantity'],r['method']):float(r['order_fit']) for r in csv.DictReader(open('$work/conv/convergence_orders.csv'))}
s={(r['edge_nominal_m'],r['class']):r for r in csv.DictReader(open('$work/conv/convergence_summary.csv'))}
p=o[('inside_far','rms','initial')]
c1,c2=float(s[('12.4','crossing')]['actuators_per_apex']),float(s[('6.2','crossing')]['actuators_per_apex'])
e1,e2=float(s[('12.4','all')]['rms_improved_mm']),float(s[('6.2','all')]['rms_improved_mm'])
n=sum(float(s[('6.2',c)]['actuators_per_apex']) for c in ['inside_far','inside_near','crossing','outside_near','outside_far','released_all','released_some'])
print('order inside_far initial %.2f, crossing %.1f -> %.1f, improved RMS %.4f -> %.4f mm, actuators %g'%(p,c1,c2,e1,e2,n))
sys.exit(0 if 2.5<p<3.5 and 0.35<c2/c1<0.65 and e2<e1 and n==2226 else 1)\""

check "the displaced-S_G experiment's standard column reproduces the interpolator's improved RMS" "'$py' -c \"
import csv,sys
s={(r['edge_nominal_m'],r['class']):float(r['rms_improved_mm']) for r in csv.DictReader(open('$work/conv/convergence_summary.csv'))}
d={(r['edge_nominal_m'],r['class']):float(r['rms_improved_standard_mm']) for r in csv.DictReader(open('$work/conv/convergence_displaced_sg.csv'))}
ok=all(abs(d[(e,c)]-s[(e,c)])<=1e-5+1e-4*s[(e,c)] for e in ('12.4','6.2') for c in ('all','crossing','inside_far'))
print('all-actuator improved RMS, database / in memory: %.6f / %.6f mm'%(s[('12.4','all')],d[('12.4','all')]))
sys.exit(0 if ok else 1)\""

db="$work/conv/work/convergence_e6.2.h5"
"$fastcal" -q error-study --map --map-apexes foo --db "$db" --no-plot --out-dir "$work/bad" 2>"$work/err"
check "an unknown --map-apexes is refused" "[ \$? -ne 0 ] && grep -q \"give 'centroids'\" '$work/err'"
"$fastcal" -q error-study --map --map-apexes random --map-count 4 --db "$db" --threads 2 --out-dir "$work/map" > "$work/stdout" 2>"$work/stderr"
rc=$?
cat "$work/stdout"
check "--map exits 0" "[ $rc -eq 0 ] || { cat '$work/stderr'; false; }"
check "map plots written" "[ -s '$work/map/map.png' ] && [ -s '$work/map/map_profile.png' ]"
check "map: 4 converged apexes, classes add up to 2226, improved below initial" "'$py' -c \"
import csv,sys
rows=list(csv.DictReader(open('$work/map/map.csv')))
cl=['inside_far','inside_near','crossing','outside_near','outside_far','released_all','released_some']
ok=len(rows)==4 and all(r['converged']=='1' and sum(int(r['n_'+c]) for c in cl)==2226 and
   0<float(r['rms_improved_mm'])<float(r['rms_initial_mm']) for r in rows)
sys.exit(0 if ok else 1)\""
check "map: on a six-paraboloid database the edge model has no neighbours to fit on, so edge-model = improved" "'$py' -c \"
import csv,sys
rows=list(csv.DictReader(open('$work/map/map.csv')))
ok=len(rows)==4 and all(abs(float(r['rms_edge_mm'])-float(r['rms_improved_mm']))<=1e-6 for r in rows)
sys.exit(0 if ok else 1)\""

"$fastcal" -q error-study --edge-probe --edge-probes 2 --edge-epsilons-deg 0.0001 --out-dir "$work/probe" > "$work/stdout" 2>"$work/stderr"
rc=$?
cat "$work/stdout"
check "--edge-probe exits 0" "[ $rc -eq 0 ] || { cat '$work/stderr'; false; }"
check "stroke change across the edge = minus the target's change there (to 20 % + 0.05 mm)" "'$py' -c \"
import csv,sys
rows=list(csv.DictReader(open('$work/probe/edge_probe.csv')))
ok=len(rows)==2 and all(r['converged']=='1' and abs(float(r['jump_mm'])+float(r['target_jump_mm']))<0.2*abs(float(r['target_jump_mm']))+0.05 for r in rows)
sys.exit(0 if ok else 1)\""
exit $fail
