"""predict-coscan (this directory's episodes.csv) against every classical
planner and ncm-r40 of benchmarks/eval-issue12 on the same episodes (the
dungeon test maps, 4 robots): mean T95 per size class and over all, the
relative difference, a bootstrap 95 % interval (2,000 resamples, seed 0).
usage: python3 benchmarks/eval-issue12-predict-area-dungeon/pair_classical.py"""
import csv, random, statistics

def t95(r):
    return float(r['t95']) if r['t95'] not in ('', '-1') else float(r['steps'])

here = 'benchmarks/eval-issue12-predict-area-dungeon/episodes.csv'
A = {r['map']: r for r in csv.DictReader(open(here))}
old = [r for r in csv.DictReader(open('benchmarks/eval-issue12/episodes.csv')) if r['robots'] == '4' and r['map'] in A]
print('dungeon test maps, 4 robots, predict-coscan (area) vs the classical planners of benchmarks/eval-issue12 on the same episodes')
print('missed T95 predict-coscan:', sum(1 for r in A.values() if r['t95'] in ('', '-1')))
for pl in ['coscan', 'hungarian', 'voronoi', 'mtsp', 'nearest', 'utility', 'ncm']:
    B = {r['map']: r for r in old if r['planner'] == pl}
    label = 'ncm-r40 (eval-issue12 ncm)' if pl == 'ncm' else pl
    for grp in ['small', 'medium', 'large', None]:
        keys = [k for k in A if k in B and (grp is None or A[k]['size_class'] == grp)]
        if not keys:
            continue
        ps = [(t95(A[k]), t95(B[k])) for k in keys]
        rnd = random.Random(0)
        bs = []
        for _ in range(2000):
            s = [ps[rnd.randrange(len(ps))] for _ in ps]
            bs.append(100 * (statistics.mean(x for x, _ in s) / statistics.mean(y for _, y in s) - 1))
        bs.sort()
        ma, mb = statistics.mean(x for x, _ in ps), statistics.mean(y for _, y in ps)
        miss = sum(1 for k in keys if B[k]['t95'] in ('', '-1'))
        print(f"vs {label:9s} {grp or 'all':7s} n={len(ps):2d} {ma:6.1f} vs {mb:6.1f} {100 * (ma / mb - 1):+5.1f}% [{bs[50]:+5.1f}, {bs[1949]:+5.1f}] (its missed T95: {miss})")
