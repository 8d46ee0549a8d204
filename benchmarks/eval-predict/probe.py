"""Paired T95 of 20-episode probe rows against CoScan on the same episodes
(benchmarks/eval-lookahead's CoScan rows): mean T95, the relative difference
and a bootstrap 95 % interval (2,000 resamples, seed 0).

usage: python3 benchmarks/eval-predict/probe.py LABEL=EPISODES.csv[:PLANNER] ...
(PLANNER defaults to predict-coscan)"""
import csv, random, statistics, sys

def load(p, planner):
    return {(r['map'], r['robots'], r['seed']): r for r in csv.DictReader(open(p)) if r['planner'] == planner}

def t95(r):
    v = r['t95']
    return float(v) if v not in ('', '-1') else float(r['steps'])

base = load('benchmarks/eval-lookahead/episodes.csv', 'coscan')
for arg in sys.argv[1:]:
    label, spec = arg.split('=', 1)
    path, _, planner = spec.partition(':')
    R = load(path, planner or 'predict-coscan')
    for grp in ['small', 'medium', None]:
        ps = [(t95(R[k]), t95(base[k])) for k in R if k in base and (grp is None or R[k]['size_class'] == grp)]
        rnd = random.Random(0)
        bs = []
        for _ in range(2000):
            s = [ps[rnd.randrange(len(ps))] for _ in ps]
            bs.append(100 * (statistics.mean(x for x, _ in s) / statistics.mean(y for _, y in s) - 1))
        bs.sort()
        ma, mb = statistics.mean(x for x, _ in ps), statistics.mean(y for _, y in ps)
        print(f"{label:22s} {grp or 'all':7s} n={len(ps):2d} {ma:6.1f} vs coscan {mb:6.1f} {100 * (ma / mb - 1):+5.1f}% [{bs[50]:+5.1f}, {bs[1949]:+5.1f}]")
