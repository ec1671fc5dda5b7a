#!/usr/bin/env bash
# kill -9 at random moments (issue 17): 20 kills of a small build and 20 of a merge, the
# moments drawn from a seed that is printed (KILL_SEED=N reruns the same moments). The
# build is killed again and again while it is resumed (each kill lands in a --resume run
# of the previous kill's journal: the model load, the journal replay, a chain, a
# snapshot or the final write), then resumed to the end: the database must equal an
# uninterrupted build's bit for bit (entry tables and strokes, compare_databases.py),
# and no temporary file of a killed run may be left. Each merge kill is followed by a
# plain rerun of the merge, which must write the same database bit for bit; the output
# of a killed merge is either absent or whole (never a torn file).
# Also: `build --overwrite` killed mid-rebuild leaves the old complete database intact,
# and snapshots come on time (OUT.partial appears before the build ends).
# Usage: cli_kill_test.sh FASTCAL PYTHON SOURCE_DIR
set -u
fastcal=$1 py=$2 src=$3
cli_kill_signal=KILL
. "$(dirname "$0")/cli_lib.sh"
cd "$work"
export OMP_NUM_THREADS=2
seed=${KILL_SEED:-$(date +%s)}
echo "kill seed $seed (rerun with KILL_SEED=$seed)"
RANDOM=$seed
small=(--layout small --small-rings 1 --small-zenith-deg 12 --temperatures-c 10:10:20 --threads 2)
compare() { "$py" "$src/scripts/compare_databases.py" "$1" "$2" >/dev/null; }
now() { date +%s.%N; }
# A random delay in [0, max_s) seconds with millisecond resolution.
delay() { "$py" -c "import sys; print(f'{(int(sys.argv[1]) % 100000) / 100000 * float(sys.argv[2]):.3f}')" "$((RANDOM * 32768 + RANDOM))" "$1"; }
no_temps() { [ -z "$(ls -A | grep -E '^\..*\.tmp' || true)" ]; }

# The reference build, timed: the load (until the journal appears) and the whole run.
t0=$(now)
"$fastcal" -q build "${small[@]}" --out ref.h5 & pid=$!
t_load=""
while kill -0 $pid 2>/dev/null; do
  if [ -z "$t_load" ] && [ -e ref.h5.journal ]; then t_load=$("$py" -c "print($(now) - $t0)"); fi
  sleep 0.02
done
wait $pid; rc=$?
t_all=$("$py" -c "print($(now) - $t0)")
t_load=${t_load:-1}
check "the reference build completes" "[ $rc -eq 0 ] && [ -s ref.h5 ]"
echo "reference build: ${t_all} s, of which ${t_load} s before the journal appears"
# Kill moments: every 4th kill at a random moment of the first 2 s of the run (the
# model load, before the journal is opened); the others at a random moment in the
# first 1/20 of the computing after the run has opened its journal (its PID in
# OUT.journal.lock), so that each run advances the build by at most 1/40 of it on
# average whatever the speed and the load of the machine (no floor in seconds: on a
# quiet machine the small build computes for ~2 s), and the 15 such kills walk through
# about a third of the build before the last resumes finish it.
compute_s=$("$py" -c "print(max(0.02, ($t_all - $t_load) / 20))")
kills=0 finished_early=0
moments=""
for i in $(seq 1 20); do
  "$fastcal" -q build "${small[@]}" --out k.h5 --resume --snapshot-interval-s 0.5 2>>kill_runs.err & pid=$!
  if [ $((i % 4)) -eq 0 ]; then
    d=$(delay 2); where="load"
  else
    for w in $(seq 1 3000); do
      if [ "$(cat k.h5.journal.lock 2>/dev/null)" = "$pid" ] || ! kill -0 $pid 2>/dev/null; then break; fi
      sleep 0.02
    done
    d=$(delay "$compute_s"); where="journal+"
  fi
  sleep "$d"
  if kill -9 $pid 2>/dev/null; then kills=$((kills + 1)); else finished_early=$((finished_early + 1)); fi
  wait $pid 2>/dev/null
  moments="$moments $where$d"
  if [ -e k.h5 ] && [ ! -e k.h5.journal ]; then break; fi  # the build completed before this kill
done
echo "build kill moments [s after start]:$moments ($kills killed, $finished_early finished first)"
journal_before=$( [ -e k.h5.journal ] && stat -c %s k.h5.journal || echo 0)
if [ -e k.h5.journal ]; then
  # --fixed-ear-plates is another model (another hash): it never continues a frame build.
  "$fastcal" -q build "${small[@]}" --out k.h5 --resume --fixed-ear-plates 2>err.txt; rc=$?
  check "build --fixed-ear-plates refuses to resume the frame model's journal" "[ $rc -ne 0 ] && grep -q 'refusing to resume' err.txt && grep -q model err.txt"
fi
"$fastcal" -q build "${small[@]}" --out k.h5 --resume 2>final.err; rc=$?
check "the last resume completes (journal of $journal_before bytes)" "[ $rc -eq 0 ] && [ -s k.h5 ] && [ ! -e k.h5.journal ]"
check "after $kills kills -9 the resumed build equals the uninterrupted one bit for bit" "compare ref.h5 k.h5"
check "no temporary file of a killed run is left" "no_temps && [ ! -e k.h5.partial ]"
check "at least 10 kills landed in a running build" "[ $kills -ge 10 ]"

# Merge: 20 kills at random moments of a merge (of the build with itself as two inputs,
# rewritten deflated: the slowest merge of this small set).
t0=$(now)
"$fastcal" -q merge ref.h5 k.h5 --out mref.h5 --strokes-deflate 9
t_merge=$("$py" -c "print($(now) - $t0)")
check "the reference merge equals the build" "compare ref.h5 mref.h5"
mkills=0 torn=0 moments=""
for i in $(seq 1 20); do
  d=$(delay "$("$py" -c "print(1.2 * $t_merge)")")
  rm -f m.h5
  "$fastcal" -q merge ref.h5 k.h5 --out m.h5 --strokes-deflate 9 2>/dev/null & pid=$!
  sleep "$d"
  if kill -9 $pid 2>/dev/null; then mkills=$((mkills + 1)); fi
  wait $pid 2>/dev/null
  moments="$moments $d"
  # The killed merge's output: absent, or whole and equal to the reference.
  if [ -e m.h5 ] && ! compare mref.h5 m.h5; then torn=$((torn + 1)); fi
  "$fastcal" -q merge ref.h5 k.h5 --out m.h5 --strokes-deflate 9 --overwrite 2>merge.err || torn=$((torn + 100))
  compare mref.h5 m.h5 || torn=$((torn + 1))
done
echo "merge (${t_merge} s) kill moments [s]:$moments ($mkills killed)"
check "20 merges killed at random moments and rerun: every output whole and equal bit for bit" "[ $torn -eq 0 ]"
check "no temporary file of a killed merge is left" "no_temps"
check "at least 5 kills landed in a running merge" "[ $mkills -ge 5 ]"

# build --overwrite killed mid-rebuild: the old complete database is intact.
cp ref.h5 ow.h5
sum_before=$(sha256sum <ow.h5)
"$fastcal" -q build "${small[@]}" --out ow.h5 --overwrite --snapshot-interval-s 0.2 & pid=$!
for i in $(seq 1 600); do
  if [ -e ow.h5.partial ] && [ -e ow.h5.journal ] && [ "$(stat -c %s ow.h5.journal)" -gt 100000 ]; then break; fi
  sleep 0.05
done
partial_seen=$([ -e ow.h5.partial ] && echo 1 || echo 0)
kill -9 $pid 2>/dev/null; wait $pid 2>/dev/null
check "snapshots on time: OUT.partial appears while the build runs (interval 0.2 s)" "[ $partial_seen -eq 1 ]"
check "build --overwrite killed mid-rebuild: the old complete database is unchanged" "[ \"\$(sha256sum <ow.h5)\" = '$sum_before' ]"
check "... and the partial snapshot is a separate, readable, incomplete database" \
  "'$py' -c \"import h5py,sys; f=h5py.File('ow.h5.partial','r'); sys.exit(int(f.attrs['complete']) != 0)\""
"$fastcal" -q build "${small[@]}" --out ow.h5 --overwrite --resume 2>err.txt
check "the rebuild resumes and completes, equal to the reference" "[ \$? -eq 0 ] && compare ref.h5 ow.h5 && [ ! -e ow.h5.partial ]"

# Disk full during `build` (a small tmpfs; skipped with a message when it cannot be
# mounted): exit code 1 (not a crash), a message that says so, no temporary file left,
# and the journal intact: resumed on a larger disk it completes to the reference.
for size in 256k 1m; do
  mkdir -p "tiny$size"
  if mount -t tmpfs -o size=$size tmpfs "tiny$size" 2>/dev/null; then
    "$fastcal" -q build "${small[@]}" --out "tiny$size/x.h5" 2>err.txt; rc=$?
    check "disk full ($size tmpfs) during build: exit code 1 and a clear message" \
      "[ $rc -eq 1 ] && grep -q 'disk full' err.txt && grep -q 'with --resume' err.txt"
    check "... no temporary file left and no database at OUT" \
      "[ -z \"\$(ls -A 'tiny$size' | grep -E '^\\.' || true)\" ] && [ ! -e 'tiny$size/x.h5' ]"
    n_safe=$(grep -o 'the [0-9]* entries computed so far are safe' err.txt | grep -o '[0-9]*')
    cp "tiny$size/x.h5.journal" "big$size.h5.journal"
    umount "tiny$size"
    "$fastcal" build "${small[@]}" --out "big$size.h5" --resume >res.txt 2>&1
    check "... and its journal resumes elsewhere to the reference bit for bit" "[ \$? -eq 0 ] && compare ref.h5 big$size.h5"
    n_res=$(grep -o '[0-9]* resumed, [0-9]* failed' res.txt | tail -1 | grep -o '^[0-9]*')
    check "... the message's count of entries kept ($n_safe) is the count the resume takes from the journal ($n_res)" \
      "[ -n '$n_safe' ] && [ '$n_safe' = '$n_res' ]"
  else
    echo "SKIP - cannot mount a tmpfs here (mount needs root): the full-disk build is not exercised"
  fi
done
exit $fail
