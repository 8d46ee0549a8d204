"""Paired T95 of the 20-episode teacher probes against CoScan on the same
episodes (benchmarks/eval-lookahead's CoScan rows): mean T95, the relative
difference and a bootstrap 95 % interval (2,000 resamples, seed 0)."""
import csv, random, statistics
def load(p, planner):
    return {(r['map'], r['robots'], r['seed']): r for r in csv.DictReader(open(p)) if r['planner'] == planner}
def t95(r):
    v = r['t95']
    return float(v) if v not in ('', '-1') else float(r['steps'])
base = load('benchmarks/eval-lookahead/episodes.csv', 'coscan')
rows = {
    'rollout (truth)': load('benchmarks/eval-teacher/episodes.csv', 'rollout-coscan'),
    'peek 1 m': load('benchmarks/eval-peek-1m/episodes.csv', 'peek-coscan'),
    'peek 3 m': load('benchmarks/eval-peek/episodes.csv', 'peek-coscan'),
    'peek 8 m': load('benchmarks/eval-peek-8m/episodes.csv', 'peek-coscan'),
    'lookahead 3 m': load('benchmarks/eval-lookahead/episodes.csv', 'lookahead-coscan'),
    'lookahead 8 m': load('benchmarks/eval-lookahead-8m/episodes.csv', 'lookahead-coscan'),
}
for name, R in rows.items():
    for grp in ['small', 'medium', None]:
        ps = [(t95(R[k]), t95(base[k])) for k in R if k in base and (grp is None or R[k]['size_class'] == grp)]
        rnd = random.Random(0)
        bs = []
        for _ in range(2000):
            s = [ps[rnd.randrange(len(ps))] for _ in ps]
            bs.append(100 * (statistics.mean(x for x, _ in s) / statistics.mean(y for _, y in s) - 1))
        bs.sort()
        ma, mb = statistics.mean(x for x, _ in ps), statistics.mean(y for _, y in ps)
        print(f"{name:15s} {grp or 'all':7s} n={len(ps):2d} {ma:6.1f} vs coscan {mb:6.1f} {100 * (ma / mb - 1):+5.1f}% [{bs[50]:+5.1f}, {bs[1949]:+5.1f}]")
