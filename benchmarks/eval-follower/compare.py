"""The follower that drives on (`aim eval --forward-progress F`) against the
strict follower, on the same episodes (map, robots, seed): every planner's
mean T95 with it against its rows without it (the classical planners'
`benchmarks/eval-issue12`, `predict-coscan`'s powered rows), and, with it,
`predict-coscan` against the best classical planner of each group, paired
bootstrap 95 % intervals (`paired.compare`). Markdown on stdout.

usage: python3 benchmarks/eval-follower/compare.py RUN/episodes.csv"""
import os, sys
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))
from paired import against_best, compare, episodes, missed, t95

CLASSICAL = ['nearest', 'utility', 'voronoi', 'coscan', 'mtsp', 'hungarian']
STRICT = 'benchmarks/eval-issue12/episodes.csv'
P = 'benchmarks/eval-predict/'
STRICT_SEARCH = [P + 'c5-90.csv', P + 'c5-small-10-20/episodes.csv']

run = sys.argv[1]
new = {pl: episodes(run, pl) for pl in CLASSICAL + ['predict-coscan']}
old = {pl: episodes(STRICT, pl) for pl in CLASSICAL}
old['predict-coscan'] = {}
for p in STRICT_SEARCH:
    old['predict-coscan'].update(episodes(p, 'predict-coscan'))

def groups(keys, row):
    sizes = ['small', 'medium', 'large']
    for s in sizes:
        yield s, [k for k in keys if row(k)['size_class'] == s]
    for n in ['3', '4', '5']:
        yield f'{n} robots', [k for k in keys if k[1] == n]
    for s in sizes:
        for n in ['3', '4', '5']:
            yield f'{s}, {n} robots', [k for k in keys if row(k)['size_class'] == s and k[1] == n]
    yield 'all', list(keys)

print('| planner | episodes | strict mean T95 | driving on | difference [95 % CI] | missed (strict / on) |')
print('|---|---:|---:|---:|---:|---:|')
for pl in CLASSICAL + ['predict-coscan']:
    keys = [k for k in new[pl] if k in old[pl]]
    if not keys:
        continue
    for label, ks in groups(keys, lambda k: new[pl][k]):
        if not ks or ',' in label:
            continue
        mo, mn, d, lo, hi = compare([(t95(new[pl][k]), t95(old[pl][k])) for k in ks])
        mis = f'{sum(missed(old[pl][k]) for k in ks)} / {sum(missed(new[pl][k]) for k in ks)}'
        print(f'| {pl}, {label} | {len(ks)} | {mn:.1f} | {mo:.1f} | {d:+.1f} % [{lo:+.1f}, {hi:+.1f}] | {mis} |')

print()
print('| group (both driving on) | episodes | best classical | predict-coscan mean / median T95 | best mean / median | difference [95 % CI] | missed (search / best) | strict: difference to its best |')
print('|---|---:|---|---:|---:|---:|---:|---:|')
A = new['predict-coscan']
keys = [k for k in A if all(k in new[pl] for pl in CLASSICAL)]
for label, ks in groups(keys, lambda k: A[k]):
    if not ks:
        continue
    best, (ma, mb, d, lo, hi), med_a, med_b, miss_a, miss_b = against_best(A, new, CLASSICAL, ks)
    mis = f'{miss_a} / {miss_b}'
    sk = [k for k in ks if k in old['predict-coscan'] and all(k in old[pl] for pl in CLASSICAL)]
    strict = ''
    if len(sk) == len(ks):
        sbest, (_, _, sd, slo, shi), *_ = against_best(old['predict-coscan'], old, CLASSICAL, sk)
        strict = f'{sd:+.1f} % [{slo:+.1f}, {shi:+.1f}] ({sbest})'
    print(f'| {label} | {len(ks)} | {best} | {ma:.1f} / {med_a:g} | {mb:.1f} / {med_b:g} | '
          f'{d:+.1f} % [{lo:+.1f}, {hi:+.1f}] | {mis} | {strict} |')
