#!/usr/bin/env bash
# End-to-end: `fastcal error-study` on its built-in small database (SmallLayout around
# (30, 15) deg, 5/10/15 degC): Fig. 7 errors at the 7 interior apexes, the temperature
# part at 7.5 and 12.5 degC, and the plots. The improved method must beat the initial
# one at every interior apex. Usage: cli_error_study_test.sh FASTCAL PYTHON
set -u
fastcal=$1 py=$2
. "$(dirname "$0")/cli_lib.sh"

# Bad input fails before any work.
"$fastcal" -q error-study --azimuth-deg 30 --out-dir "$work/bad" 2>"$work/err"
check "one of azimuth/zenith only is refused" "[ \$? -ne 0 ] && grep -q 'give both --azimuth-deg and --zenith-deg' '$work/err'"
"$fastcal" -q error-study --python /nonexistent/python3 --out-dir "$work/bad" 2>"$work/err"
check "a missing python is refused clearly" "[ \$? -ne 0 ] && grep -q 'not an executable' '$work/err'"

export OMP_NUM_THREADS=2
"$fastcal" -q error-study --threads 2 --out-dir "$work/out" > "$work/stdout" 2>"$work/stderr"
rc=$?
cat "$work/stdout"
check "error-study exits 0" "[ $rc -eq 0 ] || { cat '$work/stderr'; false; }"
check "fig7.csv has 7 interior apexes" "[ -f '$work/out/fig7.csv' ] && [ \$(wc -l < '$work/out/fig7.csv') -eq 8 ]"
check "improved error below the initial one at every interior apex (all and aperture actuators)" "'$py' -c \"
import csv,sys
rows=list(csv.DictReader(open('$work/out/fig7.csv')))
ok=len(rows)==7 and all(float(r['rms_improved_mm'])<float(r['rms_initial_mm']) and
   float(r['rms_aperture_improved_mm'])<float(r['rms_aperture_initial_mm']) and float(r['rms_initial_mm'])>0 for r in rows)
sys.exit(0 if ok else 1)\""
check "temperature.csv has rows between the knots (7.5 and 12.5 degC)" "grep -q ',7.5,0,' '$work/out/temperature.csv' && grep -q ',12.5,0,' '$work/out/temperature.csv'"
check "fig7.png exists and is non-empty" "[ -s '$work/out/fig7.png' ] && head -c 8 '$work/out/fig7.png' | grep -q PNG"
check "temperature.png exists and is non-empty" "[ -s '$work/out/temperature.png' ]"
exit $fail
