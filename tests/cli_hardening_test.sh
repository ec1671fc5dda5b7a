#!/usr/bin/env bash
# End-to-end hardening checks (issue 17) on the committed version-1 database
# tests/data/format_v1_small.h5 (19 points, 2 temperatures, 6 actuators) and a version-2
# copy made by `fastcal merge`: `fastcal verify` passes a good file and names the dataset
# of a flipped byte; `query --out` never writes over an input and refuses a foreign file
# without --overwrite; an unsafe entry answers ok_unsafe and --refuse-unsafe refuses it;
# a full disk (a small tmpfs, skipped with a message when it cannot be mounted) is a
# clean error.
# Usage: cli_hardening_test.sh FASTCAL PYTHON SOURCE_DIR
set -u
fastcal=$1 py=$2 src=$3
. "$(dirname "$0")/cli_lib.sh"
export OMP_NUM_THREADS=2
v1=$work/v1.h5
cp "$src/tests/data/format_v1_small.h5" "$v1"

"$fastcal" -q verify "$v1" >"$work/out" 2>"$work/err"
check "verify passes the version-1 file and says it has no checksums" "[ \$? -eq 0 ] && grep -q 'format version 1: no checksums' '$work/out'"
"$fastcal" -q merge "$v1" --out "$work/v2.h5" 2>"$work/err"
check "merge writes a version-2 copy" "[ \$? -eq 0 ] && [ -f '$work/v2.h5' ]"
"$fastcal" -q verify "$work/v2.h5" >"$work/out" 2>"$work/err"
check "verify passes the version-2 copy, checksums verified" "[ \$? -eq 0 ] && grep -q 'Fletcher-32 checksum of every chunk' '$work/out'"

# One flipped byte in the stroke table (the middle of its first chunk).
cp "$work/v2.h5" "$work/flip.h5"
"$py" - "$work/flip.h5" <<'PY'
import sys, h5py
path = sys.argv[1]
with h5py.File(path, "r") as f:
    info = f["strokes_m"].id.get_chunk_info(0)
with open(path, "r+b") as g:
    g.seek(info.byte_offset + info.size // 2)
    b = g.read(1)
    g.seek(info.byte_offset + info.size // 2)
    g.write(bytes([b[0] ^ 0x5A]))
PY
"$fastcal" -q verify "$work/flip.h5" >"$work/out" 2>"$work/err"
check "verify refuses a flipped byte, naming the dataset and the checksum" \
  "[ \$? -ne 0 ] && grep -q \"dataset 'strokes_m' is corrupt\" '$work/err' && grep -q 'Fletcher-32' '$work/err'"
"$fastcal" -q query --db "$work/flip.h5" --azimuth-deg 30 --zenith-deg 15 --temperature-c 10 >"$work/out" 2>"$work/err"
check "query refuses the corrupt database" "[ \$? -ne 0 ] && grep -q 'Fletcher-32' '$work/err' && [ ! -s '$work/out' ]"

# query --out over its own input, and over a foreign file.
sum_before=$(sha256sum <"$work/v2.h5")
"$fastcal" -q query --db "$work/v2.h5" --azimuth-deg 30 --zenith-deg 15 --temperature-c 10 --out "$work/v2.h5" 2>"$work/err"
check "query --out the database itself is refused" "[ \$? -ne 0 ] && grep -q 'is one of this command.s inputs' '$work/err'"
"$fastcal" -q query --db "$work/v2.h5" --azimuth-deg 30 --zenith-deg 15 --temperature-c 10 --out "$work/v2.h5" --overwrite 2>"$work/err"
check "... even with --overwrite, and the database is unchanged" \
  "[ \$? -ne 0 ] && [ \"\$(sha256sum <'$work/v2.h5')\" = '$sum_before' ]"
echo "my notes" >"$work/notes.txt"
"$fastcal" -q query --db "$work/v2.h5" --azimuth-deg 30 --zenith-deg 15 --temperature-c 10 --out "$work/notes.txt" 2>"$work/err"
check "query --out a foreign file is refused without --overwrite" \
  "[ \$? -ne 0 ] && grep -q 'not an output of this command' '$work/err' && grep -q 'my notes' '$work/notes.txt'"
"$fastcal" -q query --db "$work/v2.h5" --azimuth-deg 30 --zenith-deg 15 --temperature-c 10 --out "$work/notes.txt" --overwrite 2>"$work/err"
check "... and replaced with --overwrite" "[ \$? -eq 0 ] && head -1 '$work/notes.txt' | grep -q '^id,stroke_m'"
"$fastcal" -q query --db "$work/v2.h5" --azimuth-deg 30 --zenith-deg 15 --temperature-c 20 --out "$work/notes.txt" 2>"$work/err"
check "a query output is replaced by the next query" "[ \$? -eq 0 ]"

# An unsafe entry (stored safe = 0) at every point: ok_unsafe, and refused on request.
cp "$work/v2.h5" "$work/unsafe.h5"
"$py" -c "import h5py,sys; f=h5py.File(sys.argv[1],'r+'); f['entries/safe'][...]=0; f.close()" "$work/unsafe.h5"
"$fastcal" -q query --db "$work/unsafe.h5" --azimuth-deg 30 --zenith-deg 15 --temperature-c 10 --format json >"$work/out" 2>"$work/err"
check "an unsafe entry answers status ok_unsafe (strokes given)" \
  "[ \$? -eq 0 ] && grep -q '\"status\": \"ok_unsafe\"' '$work/out' && grep -q '\"any_unsafe\": true' '$work/out'"
"$fastcal" -q query --db "$work/unsafe.h5" --azimuth-deg 30 --zenith-deg 15 --temperature-c 10 --refuse-unsafe >"$work/out" 2>"$work/err"
check "--refuse-unsafe refuses it" "[ \$? -ne 0 ] && grep -q 'break a safety limit' '$work/err' && [ ! -s '$work/out' ]"
"$fastcal" -q query --db "$work/v2.h5" --azimuth-deg 30 --zenith-deg 15 --temperature-c 10 --refuse-unsafe --format json >"$work/out" 2>"$work/err"
check "a safe database answers plain ok with --refuse-unsafe" "[ \$? -eq 0 ] && grep -q '\"status\": \"ok\"' '$work/out'"
# Layout sizes and counts: refused with the flag's name (before: -3 built the default
# layout, 0 vertices built 4077 points).
"$fastcal" -q build --edge-length-m -3 --out "$work/e.h5" 2>"$work/err"
check "--edge-length-m -3 is refused, naming the flag" "[ \$? -ne 0 ] && grep -q -- '--edge-length-m -3 must be a positive length' '$work/err' && [ ! -e '$work/e.h5' ]"
"$fastcal" -q build --num-vertices 0 --out "$work/e.h5" 2>"$work/err"
check "--num-vertices 0 is refused, naming the flag" "[ \$? -ne 0 ] && grep -q -- '--num-vertices 0 must be a positive count' '$work/err'"

# Defect 16: messages that misled, each with the flag's or file's own name now.
mkdir -p "$work/dir.h5" "$work/modeldir"
cp "$src/models/fast/model.toml" "$work/modeldir/model.toml"
"$fastcal" build --layout small --out "$work/dir.h5" --overwrite >"$work/out" 2>"$work/err"
check "a directory as build --out is refused up front, even with --overwrite (was: 'the database exists', or a failure after the build)" \
  "[ \$? -ne 0 ] && grep -q -- '--out $work/dir.h5 is a directory' '$work/err' && ! grep -q 'loading model' '$work/out' '$work/err'"
"$fastcal" -q merge "$v1" --out "$work/dir.h5" 2>"$work/err"
check "a directory as merge --out is refused" "[ \$? -ne 0 ] && grep -q 'is a directory' '$work/err'"
"$fastcal" -q model-info --model "$work/modeldir" 2>"$work/err"
check "a directory as --model is named so (was: 'format_version: missing')" \
  "[ \$? -ne 0 ] && grep -q 'is a directory, not a model file (did you mean $work/modeldir/model.toml?)' '$work/err'"
"$fastcal" -q build --layout small --threads -1 --out "$work/t.h5" 2>"$work/err"
check "--threads -1 names the flag (was: 'BuildOptions: threads')" "[ \$? -ne 0 ] && grep -q -- \"--threads: '-1' is negative: give an integer >= 0\" '$work/err' && ! grep -q BuildOptions '$work/err'"
"$fastcal" -q build --layout small --snapshot-interval-s 0 --out "$work/t.h5" 2>"$work/err"
check "--snapshot-interval-s 0 names the flag" "[ \$? -ne 0 ] && grep -q -- '--snapshot-interval-s 0 must be a positive' '$work/err'"
"$fastcal" -q build --layout small --small-edge-m 400 --small-rings 3 --out "$work/t.h5" 2>"$work/err"
check "a too wide small patch names --small-edge-m (was: 'SmallLayout: edge_length_m')" \
  "[ \$? -ne 0 ] && grep -q -- '--small-edge-m 400 with --small-rings 3' '$work/err' && ! grep -q SmallLayout '$work/err'"
"$fastcal" -q build --layout small --small-zenith-deg 39 --small-rings 2 --out "$work/t.h5" 2>"$work/err"
check "a small layout reaching past the 40 deg cap is refused with its flags" \
  "[ \$? -ne 0 ] && grep -q 'past the 40 deg cap' '$work/err' && grep -q -- '--small-zenith-deg 39' '$work/err' && [ ! -e '$work/t.h5' ]"
"$fastcal" -q build --layout small --small-zenith-deg -5 --out "$work/t.h5" 2>"$work/err"
check "a negative --small-zenith-deg is refused (was: the mirrored apex)" "[ \$? -ne 0 ] && grep -q -- '--small-zenith-deg -5 is outside \\[0, 40\\]' '$work/err'"
"$fastcal" -q query --db "$work/v2.h5" --azimuth-deg 30 --zenith-deg -5 --temperature-c 10 >"$work/out" 2>"$work/err"
check "a negative query zenith is refused (was: answered for azimuth + 180)" \
  "[ \$? -ne 0 ] && grep -q 'zenith -5 deg is outside \\[0, 180\\]' '$work/err' && [ ! -s '$work/out' ]"
"$fastcal" -q export-ccx --ccx-tolerance 2 --out "$work/d.inp" 2>"$work/err"
check "--ccx-tolerance 2 names the flag (was: 'CcxDeckOptions')" "[ \$? -ne 0 ] && grep -q -- '--ccx-tolerance 2 must be in (0, 1)' '$work/err' && ! grep -q CcxDeckOptions '$work/err'"
"$fastcal" -q twin --seed -1 --out-dir "$work/tw" 2>"$work/err"
check "--seed -1 is refused (was: wrapped to 2^64-1)" "[ \$? -ne 0 ] && grep -q -- '--seed' '$work/err' && grep -q 'negative' '$work/err' && [ ! -e '$work/tw' ]"
# A database with a failed entry: info says complete (every entry has a result) and
# names the failures, as the build does (was: "(complete)" beside a build's "INCOMPLETE").
cp "$v1" "$work/failed.h5"
"$py" -c "import h5py,numpy as np,sys; f=h5py.File(sys.argv[1],'r+'); s=f['entries/status']; a=s[...]; a.flat[0]=2; s[...]=a; st=f['strokes_m']; b=st[0,0,:]; st[0,0,:]=np.nan; f.close()" "$work/failed.h5"
"$fastcal" -q info "$work/failed.h5" >"$work/out" 2>"$work/err"
check "info of a database with a failed entry says 'complete; 1 entries FAILED'" "[ \$? -eq 0 ] && grep -q '1 failed, 0 pending of .* (complete; 1 entries FAILED)' '$work/out'"
# Too soft cables: the base strokes cannot settle; the message says why.
sed -e 's|youngs_modulus = { value = 1.95e11, unit = "Pa"|youngs_modulus = { value = 2e9, unit = "Pa"|' \
    -e "s|= \"nodes.csv\"|= \"$src/models/fast/nodes.csv\"|; s|= \"actuators.csv\"|= \"$src/models/fast/actuators.csv\"|; s|= \"panels.csv\"|= \"$src/models/fast/panels.csv\"|" \
    "$src/models/fast/model.toml" >"$work/soft.toml"
"$fastcal" -q model-info --model "$work/soft.toml" 2>"$work/err"
check "too soft cables: the message names the cause (was: 'base strokes did not settle')" \
  "[ \$? -ne 0 ] && grep -q 'too soft' '$work/err'"
cat "$work/err"

# A full disk (a 16 KB tmpfs; the database is ~40 KB): a clean error, exit code 1 (not
# a crash, 139), no temporary file left behind.
mkdir -p "$work/tiny"
if mount -t tmpfs -o size=16k tmpfs "$work/tiny" 2>/dev/null; then
  "$fastcal" -q merge "$v1" --out "$work/tiny/m.h5" 2>"$work/err"; rc=$?
  check "merge onto a full disk exits 1 with a clear message (was SIGSEGV, 139)" "[ $rc -eq 1 ] && grep -q 'disk full' '$work/err'"
  check "... and leaves no file behind" "[ -z \"\$(ls -A '$work/tiny')\" ]"
  umount "$work/tiny"
else
  echo "SKIP - cannot mount a tmpfs here (mount needs root): the full-disk case is not exercised"
fi
exit $fail
