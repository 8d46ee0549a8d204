"""Paired T95 of 20-episode probe rows against CoScan on the same episodes
(benchmarks/eval-lookahead's CoScan rows): mean T95, the relative difference
and a bootstrap 95 % interval (2,000 resamples, seed 0).

usage: python3 benchmarks/eval-predict/probe.py LABEL=EPISODES.csv[:PLANNER] ...
(PLANNER defaults to predict-coscan)"""
import os, sys
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from paired import compare, episodes, missed, t95

base = episodes('benchmarks/eval-lookahead/episodes.csv', 'coscan')
for arg in sys.argv[1:]:
    label, spec = arg.split('=', 1)
    path, _, planner = spec.partition(':')
    R = episodes(path, planner or 'predict-coscan')
    for grp in ['small', 'medium', None]:
        ps = [(t95(R[k]), t95(base[k])) for k in R if k in base and (grp is None or R[k]['size_class'] == grp)]
        ma, mb, d, lo, hi = compare(ps)
        print(f"{label:22s} {grp or 'all':7s} n={len(ps):2d} {ma:6.1f} vs coscan {mb:6.1f} {d:+5.1f}% [{lo:+5.1f}, {hi:+5.1f}]")
