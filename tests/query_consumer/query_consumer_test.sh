#!/usr/bin/env bash
# Usage: query_consumer_test.sh FASTCAL QUERY_CONSUMER LINK_TXT
set -euo pipefail
fastcal=$1 consumer=$2 link_txt=$3
. "$(dirname "$0")/../cli_lib.sh"

# 1. The link closure: nothing of the FE stack on the link line, in ldd, or in the symbols.
forbidden='ceres|cholmod|umfpack|suitesparse|gomp|omp\b|fopenmp|openblas|blas|lapack|glog|gflags|metis|camd|ccolamd'
grep -Eio "$forbidden" "$link_txt" && fail "the query's link line names a library of the FE stack: $(cat "$link_txt")"
if ldd "$consumer" | grep -Ei "$forbidden"; then fail "query_consumer loads a library of the FE stack"; fi
if nm -C "$consumer" | grep -Ei 'GOMP_parallel|cholmod_|umfpack_|ceres::'; then fail "query_consumer contains FE-stack symbols"; fi
echo "link closure: $(ldd "$consumer" | awk '{print $1}' | grep -v -E '^(linux-vdso|/lib64)' | tr '\n' ' ')"

# 2. It answers as the full program does, on a real (small) database.
OMP_NUM_THREADS=2 "$fastcal" -q build --layout small --temperatures-c 10:10:30 --out "$work/small.h5"
for apex in "30 15 20" "28 14 15" "33 16.2 27.5" "25.4 15.04 10"; do
  set -- $apex
  "$fastcal" -q query --db "$work/small.h5" --azimuth-deg "$1" --zenith-deg "$2" --temperature-c "$3" --out "$work/cli.csv"
  "$consumer" "$work/small.h5" "$1" "$2" "$3" > "$work/lean.csv"
  cmp "$work/cli.csv" "$work/lean.csv" || fail "query_consumer and fastcal query differ at $apex"
done
# A refusal is a refusal (outside the 40 deg cap and the layout), an error is an error.
set +e
"$consumer" "$work/small.h5" 0 60 20 > /dev/null 2> "$work/err"; rc=$?
[ $rc -eq 3 ] || fail "a point outside the cap gave exit $rc, expected 3: $(cat "$work/err")"
echo "not a database" > "$work/bad.h5"
"$consumer" "$work/bad.h5" 30 15 20 > /dev/null 2> "$work/err"; rc=$?
[ $rc -eq 1 ] && grep -q "bad.h5" "$work/err" || fail "a corrupt file gave exit $rc: $(cat "$work/err")"
echo "PASS"
