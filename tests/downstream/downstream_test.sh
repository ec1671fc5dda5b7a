#!/usr/bin/env bash
# Usage: downstream_test.sh SOURCE_DIR BUILD_DIR
# The installed fastcal as a user gets it (docs/install.md):
#  1. `cmake --install` to a temporary prefix, then the prefix is MOVED elsewhere;
#  2. the installed program holds no path of the source or build tree;
#  3. with the source and build trees hidden (empty tmpfs mounts in a private mount
#     namespace; if this machine allows none, the check falls back to an unrelated
#     working directory, a clean environment and the path check of step 2, and says so),
#     the installed `fastcal` builds a small database with its bundled model and queries it;
#  4. tests/downstream (a separate CMake project) finds the moved package, builds a
#     program on fastcal::query and one on fastcal::fastcal; the first answers exactly as
#     `fastcal query` (byte-identical CSV), the second reads the model via FASTCAL_MODEL_DIR;
#  5. a moved install without its data and a wrong FASTCAL_MODEL_DIR fail with a message
#     naming what is missing, and write nothing.
set -euo pipefail
src=$(cd "$1" && pwd) build=$(cd "$2" && pwd)
# KEEP_WORK=1 keeps the work directory (debugging).
. "$(dirname "$0")/../cli_lib.sh"
unset FASTCAL_MODEL FASTCAL_MODEL_DIR
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-2}

# 1. Install, then move the prefix.
cmake --install "$build" --prefix "$work/prefix" > "$work/install.log"
mv "$work/prefix" "$work/moved"
prefix=$work/moved
for f in bin/fastcal share/fastcal/models/fast/model.toml share/fastcal/scripts/plot_error_study.py \
         include/fastcal/interp/interpolator.h lib/cmake/fastcal/fastcalConfig.cmake; do
  [ -e "$prefix/$f" ] || fail "the install has no $f"
done

# 2. No compiled-in path of the source or build tree.
for d in "$src" "$build"; do
  if grep -qaF "$d/" "$prefix/bin/fastcal"; then fail "the installed fastcal contains the path $d: $(grep -aoF "$d/" "$prefix/bin/fastcal" | head -3)"; fi
done

# 3. The installed program, from another directory, with the trees out of reach.
cat > "$work/installed_run.sh" <<INNER
set -euo pipefail
cd "$work"
export PATH=$prefix/bin:/usr/bin:/bin
[ -n "\${HIDE:-}" ] && { [ -r "$src/CMakeLists.txt" ] && { echo "the source tree is still readable" >&2; exit 1; }; true; }
fastcal -q build --layout small --temperatures-c 20:10:30 --out "$work/small.h5"
fastcal -q query --db "$work/small.h5" --azimuth-deg 30 --zenith-deg 15 --temperature-c 25 --out "$work/cli.csv"
fastcal error-study --help > "$work/help.txt"
grep -qF "$prefix/share/fastcal/scripts/plot_error_study.py" "$work/help.txt" || { echo "error-study's plot script is not the installed one" >&2; exit 1; }
INNER
# The build tree first: it may be inside the source tree.
hide="mount -t tmpfs none '$build' && mount -t tmpfs none '$src'"
if unshare --user --map-root-user --mount sh -c "$hide" 2> /dev/null; then
  unshare --user --map-root-user --mount sh -c "$hide && HIDE=1 bash '$work/installed_run.sh'" || fail "the installed fastcal failed with the source and build trees hidden"
  echo "installed fastcal: ran with $src and $build hidden (private mount namespace)"
else
  echo "NOTE: this machine allows no private mount namespace (unshare failed): the trees could not be hidden;" \
       "the installed fastcal runs from $work with a clean environment, and step 2 checked that it holds no path of them"
  env -i HOME="$work" bash "$work/installed_run.sh" || fail "the installed fastcal failed from $work"
fi

# 4. The downstream project against the moved package.
cmake -S "$src/tests/downstream" -B "$work/ds" -DCMAKE_BUILD_TYPE=Release -DCMAKE_PREFIX_PATH="$prefix" > "$work/ds-configure.log" \
  || { cat "$work/ds-configure.log"; fail "the downstream project does not configure against the installed package"; }
cmake --build "$work/ds" -j2 > "$work/ds-build.log" || { tail -40 "$work/ds-build.log"; fail "the downstream project does not build"; }
grep -q "fastcal_query\b" "$work/ds/CMakeFiles/downstream_query.dir/link.txt" || fail "downstream_query does not link fastcal_query"
if grep -Eio 'ceres|cholmod|umfpack|gomp|fopenmp' "$work/ds/CMakeFiles/downstream_query.dir/link.txt"; then
  fail "fastcal::query brings the FE stack onto the link line"
fi
"$work/ds/downstream_query" "$work/small.h5" 30 15 25 > "$work/ds.csv"
cmp "$work/cli.csv" "$work/ds.csv" || fail "downstream_query and the installed fastcal query differ"
FASTCAL_MODEL_DIR="$prefix/share/fastcal/models/fast" "$work/ds/downstream_model" > "$work/model.txt" || fail "downstream_model failed"
grep -q "^model " "$work/model.txt" || fail "downstream_model printed $(cat "$work/model.txt")"

# 5. Bad installs.
mkdir -p "$work/nodata/bin"
cp "$prefix/bin/fastcal" "$work/nodata/bin/"
set +e
(cd "$work" && "$work/nodata/bin/fastcal" -q build --layout small --temperatures-c 20:10:30 --out "$work/nodata.h5") 2> "$work/err"; rc=$?
set -e
[ $rc -ne 0 ] || fail "a moved install without its data ran"
grep -q "$work/nodata/share/fastcal/models/fast" "$work/err" && grep -q "FASTCAL_MODEL_DIR" "$work/err" \
  || fail "a moved install without its data gave no clear message: $(cat "$work/err")"
[ ! -e "$work/nodata.h5" ] || fail "a failed build left a file"
echo "no data: $(tail -1 "$work/err")"
set +e
(cd "$work" && FASTCAL_MODEL_DIR=$work/nowhere "$prefix/bin/fastcal" -q build --layout small --temperatures-c 20:10:30 --out "$work/wrong.h5") 2> "$work/err"; rc=$?
set -e
[ $rc -ne 0 ] || fail "a wrong FASTCAL_MODEL_DIR ran"
grep -q "FASTCAL_MODEL_DIR=$work/nowhere" "$work/err" || fail "a wrong FASTCAL_MODEL_DIR gave no clear message: $(cat "$work/err")"
[ ! -e "$work/wrong.h5" ] || fail "a failed build left a file"
echo "wrong FASTCAL_MODEL_DIR: $(tail -1 "$work/err")"
echo "PASS"
