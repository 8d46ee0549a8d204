"""The paired comparison every benchmark analysis script uses: T95 read from
an episodes.csv row (an episode that missed 95 % counts its step limit), rows
keyed by episode (map, robots, seed), and the relative difference of two
paired means with its bootstrap 95 % interval (2,000 resamples).

Scripts in a benchmarks/<dir>/ import it with
`sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))`."""
import csv, json, random, statistics

RESAMPLES = 2000

def t95(r):
    """An episode's T95, or its steps when it missed 95 %."""
    v = r['t95']
    return float(v) if v not in ('', '-1') else float(r['steps'])

def missed(r):
    return r['t95'] in ('', '-1')

def rows(path):
    """The rows of an episodes.csv, or of a run's journal (episodes.jsonl:
    the episodes finished so far, readable while the run goes on or after
    it was stopped), with the CSV's string values."""
    if not path.endswith('.jsonl'):
        return list(csv.DictReader(open(path)))
    out = []
    for line in open(path):
        r = json.loads(line)
        if 'planner' not in r:
            continue  # the journal's header
        out.append({k: ('' if v is None else str(v).lower() if isinstance(v, bool) else str(v))
                    for k, v in r.items() if not isinstance(v, list)})
    return out

def episodes(path, planner):
    """`planner`'s rows of an episodes.csv (or a journal, `rows`) by (map, robots, seed)."""
    return {(r['map'], r['robots'], r['seed']): r for r in rows(path) if r['planner'] == planner}

def compare(ps, rnd=None):
    """(mean a, mean b, a / b - 1 in %, interval low, interval high) of the
    pairs `ps` = [(a, b), ...]; `rnd` is a fresh Random(0) unless given."""
    rnd = rnd or random.Random(0)
    bs = []
    for _ in range(RESAMPLES):
        s = [ps[rnd.randrange(len(ps))] for _ in ps]
        bs.append(100 * (statistics.mean(x for x, _ in s) / statistics.mean(y for _, y in s) - 1))
    bs.sort()
    ma, mb = statistics.mean(x for x, _ in ps), statistics.mean(y for _, y in ps)
    lo, hi = bs[int(0.025 * RESAMPLES)], bs[int(0.975 * RESAMPLES) - 1]
    return ma, mb, 100 * (ma / mb - 1), lo, hi

def against_best(A, B, planners, keys):
    """`A`'s rows (by episode) against the one of `planners` (`B[planner]`:
    rows by episode) with the lowest mean T95 on `keys`, the rule every
    "best classical planner" in BENCHMARKS.md uses: (best planner, `compare`'s
    tuple, median T95 of A, of the best, missed T95 of A, of the best)."""
    best = min(planners, key=lambda pl: statistics.mean(t95(B[pl][k]) for k in keys))
    pairs = [(t95(A[k]), t95(B[best][k])) for k in keys]
    return (best, compare(pairs),
            statistics.median(a for a, _ in pairs), statistics.median(b for _, b in pairs),
            sum(missed(A[k]) for k in keys), sum(missed(B[best][k]) for k in keys))
