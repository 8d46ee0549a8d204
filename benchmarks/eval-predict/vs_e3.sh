#!/bin/bash
# Pairs a probe row (20 episodes, 4 robots) with CoScan and with the
# epoch-3 predict-coscan row (benchmarks/eval-predict/e3) on the same episodes.
# usage: benchmarks/eval-predict/vs_e3.sh LABEL DIR [PLANNER]   (PLANNER: predict-coscan)
set -e
L=$1; D=$2; P=${3:-predict-coscan}
python3 benchmarks/eval-predict/probe.py "$L=$D/episodes.csv:$P"
T=$(mktemp)
awk -F, -v p="$P" 'NR > 1 && $1 == p' "$D/episodes.csv" | sed "s/^$P,/$L,/" | cat benchmarks/eval-predict/e3/episodes.csv - > "$T"
python3 benchmarks/eval-issue12-c64/pair.py "$T" "--pair=$L:predict-coscan"
rm -f "$T"
