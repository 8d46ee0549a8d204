"""Mean steps each planner of a run takes to reach coverage thresholds
(from the coverage curves of its journal, episodes.jsonl), and the steps
between thresholds: where in an episode one planner gains on another.

usage: python3 benchmarks/eval-predict/phases.py RUN/episodes.jsonl [THRESHOLDS...]
(thresholds default to 0.3 0.5 0.7 0.8 0.9 0.95)"""
import json
import statistics
import sys

path = sys.argv[1]
th = [float(t) for t in sys.argv[2:]] or [0.3, 0.5, 0.7, 0.8, 0.9, 0.95]
rows = {}
for line in open(path):
    d = json.loads(line)
    if 'planner' in d:
        rows.setdefault(d['planner'], []).append(d)


def first(curve, t):
    """The step (1-based) at which the curve first reaches t (None: never)."""
    return next((i + 1 for i, v in enumerate(curve) if v >= t), None)


print('| planner | episodes | ' + ' | '.join(f'to {t:g}' for t in th) + ' |')
print('|---|---:|' + '---:|' * len(th))
means = {}
for planner, eps in rows.items():
    m = []
    for t in th:
        steps = [first(e['coverage_curve'], t) for e in eps]
        reached = [s for s in steps if s is not None]
        m.append(statistics.mean(reached) if len(reached) == len(steps) else float('nan'))
    means[planner] = m
    print(f'| {planner} | {len(eps)} | ' + ' | '.join(f'{v:.1f}' for v in m) + ' |')
print()
print('steps between thresholds:')
print('| planner | ' + ' | '.join(f'{a:g}-{b:g}' for a, b in zip([0] + th, th)) + ' |')
print('|---|' + '---:|' * len(th))
for planner, m in means.items():
    steps = [b - a for a, b in zip([0.0] + m, m)]
    print(f'| {planner} | ' + ' | '.join(f'{v:.1f}' for v in steps) + ' |')
