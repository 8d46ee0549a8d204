#!/usr/bin/env python3
"""The T95, completion and decision times of every episode in the given
`aim eval` journals (episodes.jsonl), one row per planner, map and robot
count: how long a search takes where it is slow.

    python3 decisions.py RUN/episodes.jsonl [RUN2/episodes.jsonl ...]
"""
import json
import statistics
import sys

print("| run | map | robots | T95 | steps | complete | decisions | decision p50 s | p99 s | sum of decisions, min |")
print("|---|---|---:|---:|---:|---|---:|---:|---:|---:|")
for path in sys.argv[1:]:
    run = path.rstrip("/").split("/")[-2]
    for line in open(path):
        d = json.loads(line)
        if "decision_ms" not in d:
            continue  # the journal's header
        ms = d["decision_ms"]
        print(
            f"| {run} | {d['map']} | {d['robots']} | {d['t95'] if d['t95'] is not None else 'missed'} | {d['steps']} "
            f"| {'yes' if d['complete'] else 'no'} | {len(ms)} | {statistics.median(ms) / 1000:.2f} "
            f"| {d['decision_ms_p99'] / 1000:.1f} | {sum(ms) / 60000:.1f} |"
        )
