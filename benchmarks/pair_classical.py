"""A planner's own run (an episodes.csv) against every classical planner and
the ncm-r40 model of benchmarks/eval-issue12 on the same episodes (map,
robots, seed): per robot count, mean T95 per size class and over all, the
relative difference, a bootstrap 95 % interval (2,000 resamples, seed 0),
and missed-T95 counts.

usage: python3 benchmarks/pair_classical.py EPISODES.csv [PLANNER]
(PLANNER defaults to predict-coscan)"""
import os, sys
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from paired import compare, episodes, missed, t95

path = sys.argv[1]
planner = sys.argv[2] if len(sys.argv) > 2 else 'predict-coscan'
A = episodes(path, planner)
ref = 'benchmarks/eval-issue12/episodes.csv'
for robots in sorted({k[1] for k in A}, key=int):
    R = {k: r for k, r in A.items() if k[1] == robots}
    print(f'{robots} robots, {planner} ({path}) vs the classical planners of {ref} on the same episodes')
    print(f'missed T95 {planner}:', sum(1 for r in R.values() if missed(r)))
    for pl in ['coscan', 'hungarian', 'voronoi', 'mtsp', 'nearest', 'utility', 'ncm']:
        B = episodes(ref, pl)
        label = 'ncm-r40 (eval-issue12 ncm)' if pl == 'ncm' else pl
        for grp in ['small', 'medium', 'large', None]:
            keys = [k for k in R if k in B and (grp is None or R[k]['size_class'] == grp)]
            if not keys:
                continue
            ma, mb, d, lo, hi = compare([(t95(R[k]), t95(B[k])) for k in keys])
            miss = sum(1 for k in keys if missed(B[k]))
            print(f"vs {label:9s} {grp or 'all':7s} n={len(keys):2d} {ma:6.1f} vs {mb:6.1f} {d:+5.1f}% [{lo:+5.1f}, {hi:+5.1f}] (its missed T95: {miss})")
