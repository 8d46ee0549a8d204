"""Paired T95 comparison of learned planners evaluated on their own (the
episodes.csv files given) against the rows of benchmarks/eval-issue12-cosine
(CoScan and the shipped models): mean T95 per group, the relative
difference, and a bootstrap 95 % interval (2,000 resamples, seed 0).
Pairs to compare: `--pair A:B` arguments (default: the session-7 pairs)."""
import csv, os, random, sys
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))
from paired import compare as paired_compare, t95
def load(p):
    rows={}
    for r in csv.DictReader(open(p)):
        rows[(r['planner'], r['map'], r['robots'], r['seed'])]=r
    return rows
old=load('benchmarks/eval-issue12-cosine/episodes.csv')
new={}
pairs=[]
for p in sys.argv[1:]:
    if p.startswith('--pair='):
        pairs.append(tuple(p[len('--pair='):].split(':')))
    else:
        new.update(load(p))
def rows(label):
    src = new if any(k[0]==label for k in new) else old
    return {(k[1],k[2],k[3]):v for k,v in src.items() if k[0]==label}
def compare(a,b,key):
    A,B=rows(a),rows(b)
    groups={}
    for k in A:
        if k not in B: continue
        g=key(A[k])
        groups.setdefault(g,[]).append((t95(A[k]),t95(B[k])))
    rnd=random.Random(0)
    res={}
    # One generator across the groups, as this script always did.
    for g,ps in sorted(groups.items()):
        res[g]=(len(ps),)+paired_compare(ps, rnd)
    return res
for a,b in pairs or [('aim-c64','aim'),('aim-c64','coscan'),('ncm-c64','ncm'),('ncm-c64','coscan')]:
    for name,key in [('size',lambda r:r['size_class']),('robots',lambda r:r['robots'])]:
        res=compare(a,b,key)
        print(a,'vs',b,'by',name)
        for g,(n,ma,mb,d,lo,hi) in res.items():
            print(f"  {g:8s} n={n:3d} {a} {ma:7.1f} {b} {mb:7.1f}  {d:+5.1f}% [{lo:+5.1f}, {hi:+5.1f}]")
    A,B=rows(a),rows(b)
    missed=lambda R:sum(1 for k in A if k in B and R[k]['t95'] in ('','-1'))
    print(f"  missed T95: {a} {missed(A)}, {b} {missed(B)}")
