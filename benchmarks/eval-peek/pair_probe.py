"""Paired T95 of the 20-episode teacher probes against CoScan on the same
episodes (benchmarks/eval-lookahead's CoScan rows): mean T95, the relative
difference and a bootstrap 95 % interval (2,000 resamples, seed 0)."""

import os, sys
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from paired import compare, episodes, missed, t95

base = episodes('benchmarks/eval-lookahead/episodes.csv', 'coscan')
rows = {
    'rollout (truth)': episodes('benchmarks/eval-teacher/episodes.csv', 'rollout-coscan'),
    'peek 1 m': episodes('benchmarks/eval-peek-1m/episodes.csv', 'peek-coscan'),
    'peek 3 m': episodes('benchmarks/eval-peek/episodes.csv', 'peek-coscan'),
    'peek 8 m': episodes('benchmarks/eval-peek-8m/episodes.csv', 'peek-coscan'),
    'lookahead 3 m': episodes('benchmarks/eval-lookahead/episodes.csv', 'lookahead-coscan'),
    'lookahead 8 m': episodes('benchmarks/eval-lookahead-8m/episodes.csv', 'lookahead-coscan'),
}
for name, R in rows.items():
    for grp in ['small', 'medium', None]:
        ps = [(t95(R[k]), t95(base[k])) for k in R if k in base and (grp is None or R[k]['size_class'] == grp)]
        ma, mb, d, lo, hi = compare(ps)
        print(f"{name:15s} {grp or 'all':7s} n={len(ps):2d} {ma:6.1f} vs coscan {mb:6.1f} {d:+5.1f}% [{lo:+5.1f}, {hi:+5.1f}]")
