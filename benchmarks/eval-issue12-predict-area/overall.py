"""Mean and median T95 of a 90-episode row against CoScan of
benchmarks/eval-issue12-cosine over all its episodes, with a paired bootstrap
95 % interval of the relative difference (2,000 resamples, seed 0).
usage: python3 benchmarks/eval-issue12-predict-area/overall.py EPISODES.csv [PLANNER]"""
import csv, random, statistics, sys

def load(p, pl):
    return {(r['map'], r['robots'], r['seed']): r for r in csv.DictReader(open(p)) if r['planner'] == pl}

def t95(r):
    return float(r['t95']) if r['t95'] not in ('', '-1') else float(r['steps'])

A = load(sys.argv[1], sys.argv[2] if len(sys.argv) > 2 else 'predict-coscan')
B = load('benchmarks/eval-issue12-cosine/episodes.csv', 'coscan')
ps = [(t95(A[k]), t95(B[k])) for k in A if k in B]
rnd = random.Random(0)
bs = []
for _ in range(2000):
    s = [ps[rnd.randrange(len(ps))] for _ in ps]
    bs.append(100 * (statistics.mean(x for x, _ in s) / statistics.mean(y for _, y in s) - 1))
bs.sort()
ma, mb = statistics.mean(x for x, _ in ps), statistics.mean(y for _, y in ps)
print(f"n={len(ps)} mean {ma:.1f} vs coscan {mb:.1f}: {100 * (ma / mb - 1):+.1f} % [{bs[50]:+.1f}, {bs[1949]:+.1f}]; "
      f"median {statistics.median(x for x, _ in ps)} vs {statistics.median(y for _, y in ps)}")
