#!/usr/bin/env bash
# The main job on the bundled default FAST model, small enough for a first run:
# form-find the base state, print the model summary, solve the net at -10 degC, and
# build a real (small) open-loop control database: the built-in patch of 6 six-node
# triangles (19 standard paraboloids) at 10, 20 and 30 degC. Results in ./out.
set -euo pipefail
cd "$(dirname "$0")/.."
mkdir -p out
build/app/fastcal formfind --out out/base_state.json --strokes-out out/s0.csv
build/app/fastcal model-info
build/app/fastcal solve --temperature-c -10 --out out/solve_minus10.json
/usr/bin/python3 scripts/check_equilibrium.py out/solve_minus10.json
build/app/fastcal build --layout small --temperatures-c 10:10:30 --out out/small.h5 --overwrite
build/app/fastcal info --db out/small.h5
