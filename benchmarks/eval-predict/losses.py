"""How often predict-coscan (the powered evaluation's runs) is slower than
CoScan on the same episode, per robot count, and the episodes it loses
most: the share of losses, the median relative T95 difference and the six
worst episodes with their size class and both T95s.

usage: python3 benchmarks/eval-predict/losses.py CSV [CSV ...]"""
import os, sys
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))
from paired import episodes, t95

A = {}
for p in sys.argv[1:]:
    A.update(episodes(p, 'predict-coscan'))
C = episodes('benchmarks/eval-issue12/episodes.csv', 'coscan')
for n in sorted({k[1] for k in A}, key=int):
    rows = sorted((t95(A[k]) / t95(C[k]) - 1, k, t95(A[k]), t95(C[k]), A[k]['size_class'])
                  for k in A if k[1] == n and k in C)
    d = [r[0] for r in rows]
    print(f'{n} robots: {len(d)} episodes, {sum(x > 0 for x in d)} slower than CoScan, '
          f'median {100 * d[len(d) // 2]:+.1f} %')
    for x, k, a, c, size in rows[-6:]:
        print(f'  {100 * x:+.0f} %  {k[0]} ({size}): {a:g} against {c:g}')
