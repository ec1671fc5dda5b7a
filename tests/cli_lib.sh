# The common preamble of the CLI test scripts (tests/cli_*_test.sh,
# tests/downstream/downstream_test.sh, tests/query_consumer/query_consumer_test.sh).
# Each script sets its own shell options and reads its own arguments, then sources it:
#   . "$(dirname "$0")/cli_lib.sh"        (from tests/; "$(dirname "$0")/../cli_lib.sh" below)
# It defines:
#   work              a new temporary directory (mktemp -d). When the script exits, the
#                     script's background jobs still running are sent SIGTERM (SIGKILL if
#                     the script set cli_kill_signal=KILL before sourcing), then the
#                     directory is removed, unless KEEP_WORK is set in the environment
#                     (debugging). The script's exit status is kept.
#   check NAME COND   evaluates the shell condition COND (a string, eval'd in the caller's
#                     variables); prints "ok   - NAME", or "FAIL - NAME" and sets fail=1.
#   fail              the variable: 0 until a check fails; such a script ends `exit $fail`.
#   fail MESSAGE...   the function, for scripts that stop at the first failure: prints
#                     "FAIL: MESSAGE" on stderr and exits 1.
# Safe under `set -euo pipefail`: the cleanup never fails.

work=$(mktemp -d)
cli_cleanup() {
  local left
  left=$(jobs -p)
  [ -z "$left" ] || kill -"${cli_kill_signal:-TERM}" $left 2> /dev/null || true
  [ -n "${KEEP_WORK:-}" ] || rm -rf "$work"
}
trap cli_cleanup EXIT

fail=0
check() { if eval "$2"; then echo "ok   - $1"; else echo "FAIL - $1"; fail=1; fi; }
fail() { echo "FAIL: $*" >&2; exit 1; }
