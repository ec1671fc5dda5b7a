#!/usr/bin/env bash
# fastcal serve as a program: token and address rules, strokes equal to `fastcal query`,
# SIGHUP reload, SIGTERM with requests in flight, kill -9 and restart (loopback only).
# Usage: cli_serve_test.sh FASTCAL MAKE_DB PYTHON3 SOURCE_DIR
set -euo pipefail
exec "$3" "$4/tests/cli_serve_test.py" "$1" "$2"
