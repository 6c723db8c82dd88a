"""The All rows of scripts/ablation.sh runs as a Markdown table: python3 scripts/ablation_summary.py OUT"""
import json, glob, sys
out = sys.argv[1] if len(sys.argv) > 1 else 'ablation'
rows = {}
for f in sorted(glob.glob(f'{out}/*-h[12]/report.json')):
    name = f.split('/')[-2]
    cfg, h = name.rsplit('-h', 1)
    r = json.load(open(f))
    for m, rs in r['methods'].items():
        a = [x for x in rs if x['transformation'] == 'All'][0]
        rows.setdefault((cfg, m), {})[h] = a
order = ['paper','default','hard','sf1','sf4','v16','v128','v256','hard-v128','t256','t4096','sihks','wks']
print('| configuration | method | EER h1 | FPR@1% h1 | mAP h1 | NN h1 | EER h2 | FPR@1% h2 | mAP h2 | NN h2 |')
print('|---|---|---|---|---|---|---|---|---|---|')
for cfg in order + sorted({c for c,_ in rows} - set(order)):
    for m in ['ssbof','bof','shapedna']:
        if (cfg, m) not in rows: continue
        if m == 'shapedna' and cfg != 'default': continue
        d = rows[(cfg, m)]
        cells = []
        for h in ['1','2']:
            a = d.get(h)
            cells += [f"{100*a['eer']:.2f}%", f"{100*a['fpr_at_fnr_1']:.1f}%", f"{a['map']:.3f}", f"{a['nearest_neighbour']:.3f}"] if a else ['']*4
        print(f"| {cfg} | {m} | " + ' | '.join(cells) + ' |')
