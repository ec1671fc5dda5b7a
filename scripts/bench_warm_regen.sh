#!/usr/bin/env bash
# Warm-started regeneration against the cold build of the same model (issue 16,
# docs/benchmarks.md "Warm-started regeneration"): ROUNDS rounds, each a cold and a
# warm build of MODEL one after the other (the order alternates from round to round, so
# that a changing load hits both alike), 2 threads, OPENBLAS_NUM_THREADS=1. Prints the
# CPU model, the load before every build, wall / user / system time and peak memory of
# every build (/usr/bin/time), the per-entry work stored in the databases (Newton
# iterations, the summed per-entry calibration wall time), the medians and the warm/cold
# ratios, and the largest warm-cold stroke difference (every round's warm table must
# equal its cold one to the calibration's tolerance, with the same statuses).
#
# Usage: scripts/bench_warm_regen.sh FASTCAL MODEL.toml OLD.h5 WORK_DIR ROUNDS [BUILD ARGS...]
#   BUILD ARGS: the layout and temperatures of OLD.h5, e.g.
#     --layout small --small-rings 2 --temperatures-c 10,20,30     (a patch)
#     (nothing)                                                    (the full default database)
# The databases go to WORK_DIR (cold_R.h5, warm_R.h5; each round overwrites its own), with
# each build's log (cold_R.log, warm_R.log).
set -euo pipefail
fastcal=$1 model=$2 old=$3 work=$4 rounds=$5
shift 5
py=${PYTHON:-/usr/bin/python3}
mkdir -p "$work"
export OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=2
echo "cpu: $(lscpu | sed -n 's/^Model name: *//p'), $(nproc) cores online"
echo "fastcal: $("$fastcal" --version)"
echo "model: $model  old database: $old  build args: $*"
run() {  # kind round
  local kind=$1 round=$2 extra=()
  shift 2
  local out="$work/${kind}_$round.h5"
  [ "$kind" = warm ] && extra=(--warm-start "$old")
  echo "load before $kind round $round: $(cut -d' ' -f1-3 /proc/loadavg)  ($(date -u +%H:%M:%S) UTC)"
  /usr/bin/time -o "$work/${kind}_$round.time" -f "$kind round $round: wall %e s, user %U s, sys %S s, peak RSS %M kB" \
    "$fastcal" build "$@" --model "$model" --threads 2 --overwrite --out "$out" "${extra[@]}" >"$work/${kind}_$round.log" 2>&1 || true
  cat "$work/${kind}_$round.time"
  # The build's own work counts (calib/build.h, BuildWork): Newton, Krylov, factorisations, thread CPU.
  grep -o 'work: .*' "$work/${kind}_$round.log" | sed "s/^/$kind round $round /" || echo "$kind round $round: no work line (see $work/${kind}_$round.log)"
  # Where the wall time goes besides the chains (calib/build.h, BuildTimes).
  grep -o 'times: .*' "$work/${kind}_$round.log" | sed "s/^/$kind round $round /" || true
}
for r in $(seq 1 "$rounds"); do
  if [ $((r % 2)) -eq 1 ]; then run cold "$r" "$@"; run warm "$r" "$@"; else run warm "$r" "$@"; run cold "$r" "$@"; fi
done 2>&1 | tee "$work/times.txt"
"$py" - "$work" "$rounds" <<'EOF'
import re, sys, statistics as st
import h5py, numpy as np
work, rounds = sys.argv[1], int(sys.argv[2])
times = {}
for line in open(work + '/times.txt'):
    m = re.match(r'(cold|warm) round (\d+): wall ([\d.]+) s, user ([\d.]+) s, sys ([\d.]+) s, peak RSS (\d+) kB', line)
    if m: times[(m[1], int(m[2]))] = tuple(float(x) for x in m.groups()[2:])
cpu = {k: [] for k in ('cold', 'warm')}; wall = {k: [] for k in ('cold', 'warm')}; entry = {k: [] for k in ('cold', 'warm')}
worst = 0.0; same_status = True
for r in range(1, rounds + 1):
    tab = {}
    for k in ('cold', 'warm'):
        with h5py.File(f'{work}/{k}_{r}.h5', 'r') as f:
            it = f['entries/iterations'][()]; ts = f['entries/time_s'][()]; ok = f['entries/status'][()]
            tab[k] = (f['strokes_m'][()], f['entries/actuator_status'][()])
        w, u, s_, rss = times[(k, r)]
        cpu[k].append(u + s_); wall[k].append(w); entry[k].append(ts.sum())
        print(f'{k} round {r}: {it.size} entries, Newton iterations total {it.sum()}, mean {it.mean():.3f}, max {it.max()}, '
              f'{(it > 3).sum()} entries > 3; summed entry wall {ts.sum():.1f} s; build wall {w:.1f} s, CPU {u + s_:.1f} s, peak {rss / 1024:.0f} MB')
    d = np.nanmax(np.abs(tab['cold'][0] - tab['warm'][0])); worst = max(worst, d)
    same_status &= bool((tab['cold'][1] == tab['warm'][1]).all())
med = lambda v: st.median(v)
print(f'median CPU (user+sys): cold {med(cpu["cold"]):.1f} s, warm {med(cpu["warm"]):.1f} s, warm/cold {med(cpu["warm"]) / med(cpu["cold"]):.3f}')
print(f'median wall: cold {med(wall["cold"]):.1f} s, warm {med(wall["warm"]):.1f} s, warm/cold {med(wall["warm"]) / med(wall["cold"]):.3f}')
print(f'median summed entry wall: cold {med(entry["cold"]):.1f} s, warm {med(entry["warm"]):.1f} s')
print(f'largest warm-cold stroke difference {worst:.3g} m; identical statuses: {same_status}')
sys.exit(0 if worst < 1e-7 and same_status else 1)
EOF
