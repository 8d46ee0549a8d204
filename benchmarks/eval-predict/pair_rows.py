"""Paired T95 of two rows on the same episodes: mean T95 per size class and
over all, the relative difference of the first to the second, a bootstrap
95 % interval (2,000 resamples, seed 0), how many episodes differ, and the
median T95s.

usage: python3 benchmarks/eval-predict/pair_rows.py A=EPISODES.csv[:PLANNER] B=EPISODES.csv[:PLANNER]
(PLANNER defaults to predict-coscan)"""
import csv, random, statistics, sys

def load(spec):
    label, rest = spec.split('=', 1)
    path, _, planner = rest.partition(':')
    planner = planner or 'predict-coscan'
    rows = {(r['map'], r['robots'], r['seed']): r for r in csv.DictReader(open(path)) if r['planner'] == planner}
    return label, rows

def t95(r):
    v = r['t95']
    return float(v) if v not in ('', '-1') else float(r['steps'])

(la, A), (lb, B) = load(sys.argv[1]), load(sys.argv[2])
for grp in ['small', 'medium', 'large', None]:
    ps = [(t95(A[k]), t95(B[k])) for k in A if k in B and (grp is None or A[k]['size_class'] == grp)]
    if not ps:
        continue
    rnd = random.Random(0)
    bs = []
    for _ in range(2000):
        s = [ps[rnd.randrange(len(ps))] for _ in ps]
        bs.append(100 * (statistics.mean(x for x, _ in s) / statistics.mean(y for _, y in s) - 1))
    bs.sort()
    ma, mb = statistics.mean(x for x, _ in ps), statistics.mean(y for _, y in ps)
    differ = sum(1 for x, y in ps if x != y)
    print(f"{la} vs {lb} {grp or 'all':7s} n={len(ps):2d} {ma:6.1f} vs {mb:6.1f} {100 * (ma / mb - 1):+5.1f}% [{bs[50]:+5.1f}, {bs[1949]:+5.1f}] ({differ} differ; medians {statistics.median(x for x, _ in ps):g} vs {statistics.median(y for _, y in ps):g})")
