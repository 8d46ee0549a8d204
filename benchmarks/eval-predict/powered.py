"""The powered evaluation of one planner's rows (several episodes.csv files
of the same planner, e.g. shards) against the classical planners of
benchmarks/eval-issue12 on the same episodes (map, robots, seed): for every
group (map source x size class, size class, robot count, source x robot
count), the best classical planner of that group (lowest mean T95 on the
group's episodes), both means and medians, the relative difference with its
paired bootstrap 95 % interval (2,000 resamples, seed 0) and missed-T95
counts. Markdown on stdout.

usage: python3 benchmarks/eval-predict/powered.py PLANNER CSV [CSV ...]"""
import os, sys
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))
from paired import against_best, episodes

CLASSICAL = ['nearest', 'utility', 'voronoi', 'coscan', 'mtsp', 'hungarian']
REF = 'benchmarks/eval-issue12/episodes.csv'

planner, paths = sys.argv[1], sys.argv[2:]
A = {}
for p in paths:
    A.update(episodes(p, planner))
B = {pl: episodes(REF, pl) for pl in CLASSICAL}

def source(k):
    m = k[0]
    if m.startswith('procedural-'):
        return 'procedural'
    if m.startswith('img_'):
        return 'dungeon'
    return 'ros'

def row(label, keys):
    keys = [k for k in keys if all(k in B[pl] for pl in CLASSICAL)]
    if not keys:
        return
    best, (ma, mb, d, lo, hi), med_a, med_b, miss_a, miss_b = against_best(A, B, CLASSICAL, keys)
    flag = '**' if hi < -15.0 else ('*' if d <= -15.0 else '')
    print(f'| {label} | {len(keys)} | {best} | {ma:.1f} / {med_a:g} | {mb:.1f} / {med_b:g} | '
          f'{flag}{d:+.1f} %{flag} [{lo:+.1f}, {hi:+.1f}] | {miss_a} / {miss_b} |')

print(f'| group | episodes | best classical | {planner} mean / median T95 | best classical mean / median | difference [95 % CI] | missed T95 ({planner} / best) |')
print('|---|---:|---|---:|---:|---:|---:|')
keys = list(A)
sizes = ['small', 'medium', 'large']
for src in ['procedural', 'dungeon', 'ros']:
    for s in sizes:
        row(f'{src} {s}', [k for k in keys if source(k) == src and A[k]['size_class'] == s])
for s in sizes:
    row(f'all {s}', [k for k in keys if A[k]['size_class'] == s])
for n in sorted({k[1] for k in keys}, key=int):
    row(f'{n} robots', [k for k in keys if k[1] == n])
for src in ['procedural', 'dungeon', 'ros']:
    for n in sorted({k[1] for k in keys}, key=int):
        row(f'{src}, {n} robots', [k for k in keys if source(k) == src and k[1] == n])
row('all', keys)
