#!/usr/bin/env python3
"""One setting's runs as the tuning log shows them: per row (method or
variant) the QSD score > 0 % and > 60 % (mean ± std over runs, from
`qsd score --format json`), the final running return (the monitor's R at
the last metrics line, mean over agents) and the population's final Div.

    scripts/protocol-summary.py SCORES_JSON
"""
import json,collections,sys
d=json.load(open(sys.argv[1]))
t=d['tables'][0]['tasks'][0]
print('R_max', t['rmax'])
rows=collections.OrderedDict()
for r in t['runs']:
    L=[json.loads(l) for l in open(r['dir']+'/metrics.jsonl')]
    R=sum(L[-1]['R'])/len(L[-1]['R'])
    rows.setdefault(r['method'],[]).append((r['qsd_score'],r['qsd_score_above_60'],R, L[-1]['div'] or 0))
print('| variant | runs | score > 0 % | score > 60 % | final running R | final Div |')
print('|---|---|---|---|---|---|')
for k,v in rows.items():
    n=len(v); f=lambda i: sum(x[i] for x in v)/n
    sd=lambda i: (sum((x[i]-f(i))**2 for x in v)/max(1,n-1))**.5
    name=k.replace('qsd-pbt-lambda-target-archive-bd_estimator-credit-dense','qsd-pbt +archive +dense').replace('bd_estimator-','').replace('lambda-','')
    print(f'| {name} | {n} | {f(0):.3f} ± {sd(0):.3f} | {f(1):.3f} ± {sd(1):.3f} | {f(2):.1f} ± {sd(2):.1f} | {f(3):.3f} |')
