"""Paired T95 of two rows on the same episodes: mean T95 per size class and
over all, the relative difference of the first to the second, a bootstrap
95 % interval (2,000 resamples, seed 0), how many episodes differ, and the
median T95s.

usage: python3 benchmarks/eval-predict/pair_rows.py A=EPISODES.csv[:PLANNER] B=EPISODES.csv[:PLANNER]
(PLANNER defaults to predict-coscan)"""
import os, sys
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from paired import compare, episodes, missed, t95
import statistics

def load(spec):
    label, rest = spec.split('=', 1)
    path, _, planner = rest.partition(':')
    return label, episodes(path, planner or 'predict-coscan')

(la, A), (lb, B) = load(sys.argv[1]), load(sys.argv[2])
for grp in ['small', 'medium', 'large', None]:
    ps = [(t95(A[k]), t95(B[k])) for k in A if k in B and (grp is None or A[k]['size_class'] == grp)]
    if not ps:
        continue
    ma, mb, d, lo, hi = compare(ps)
    differ = sum(1 for x, y in ps if x != y)
    print(f"{la} vs {lb} {grp or 'all':7s} n={len(ps):2d} {ma:6.1f} vs {mb:6.1f} {d:+5.1f}% [{lo:+5.1f}, {hi:+5.1f}] ({differ} differ; medians {statistics.median(x for x, _ in ps):g} vs {statistics.median(y for _, y in ps):g})")
