"""Tables of a scripts/ablation.sh study.

    python3 scripts/ablation_summary.py OUT [JSON]

Prints Markdown: the "All" rows of every configuration (both halves), then
the per-transformation EER of `default` against the two baselines (`paper`
SS-BoF and BoF, and Shape DNA) on each half, with a check that the default
beats both on every row. With JSON, writes all of it there too.
"""
import glob
import json
import sys

out = sys.argv[1] if len(sys.argv) > 1 else 'ablation'
json_out = sys.argv[2] if len(sys.argv) > 2 else None

# What each configuration name means (scripts in docs/studies/2026-12-13-retrieval-study.md).
DESCRIBE = {
    'paper': "the paper, literally: HKS (eq. 3-4) t = 1024·1.32^i, 6 scales; V = 48; soft σ = 2 × median centre distance (Sec. 3.3); SS-BoF t = 1024; raw bags, L1",
    'hks-size': "HKS; σ = 2 × median cluster size (Sec. 4); raw bags (heatseek's previous default)",
    'hks-hard': "HKS; hard quantization; raw bags",
    'hks-size-sf1': "HKS; σ = 1 × median cluster size",
    'hks-size-sf4': "HKS; σ = 4 × median cluster size",
    'hks-size-v16': "HKS; σ cluster size; V = 16",
    'hks-size-v128': "HKS; σ cluster size; V = 128",
    'hks-size-v256': "HKS; σ cluster size; V = 256",
    'hks-size-t256': "HKS; σ cluster size; SS-BoF t = 256",
    'hks-size-t4096': "HKS; σ cluster size; SS-BoF t = 4096",
    'hks-size-hellinger': "HKS; σ cluster size; Hellinger bags",
    'hks-size-hellinger-qe4': "HKS; σ cluster size; Hellinger bags; query expansion 4",
    'hks-hard-hellinger-qe4': "HKS; hard; Hellinger bags; query expansion 4",
    'sihks-size': "SI-HKS (Bronstein-Kokkinos 2010); σ cluster size; raw bags",
    'sihks-hard-hellinger-qe4': "SI-HKS; hard; Hellinger bags; query expansion 4",
    'wks-size': "WKS (Aubry et al. 2011); σ cluster size; raw bags",
    'wks-hard-hellinger-qe4': "WKS; hard; Hellinger bags; query expansion 4",
    'log-size': "log-HKS; σ cluster size; raw bags",
    'log-center': "log-HKS; σ centre distance; raw bags",
    'log-hard': "log-HKS; hard quantization; raw bags",
    'log-hard-l1': "log-HKS; hard; bags / ‖f‖₁",
    'log-hard-hellinger': "log-HKS; hard; Hellinger bags √(f/‖f‖₁)",
    'log-hard-hellinger-qe1': "log-HKS; hard; Hellinger; query expansion 1",
    'log-hard-hellinger-qe2': "log-HKS; hard; Hellinger; query expansion 2",
    'log-hard-hellinger-qe4': "log-HKS; hard; Hellinger; query expansion 4",
    'log-hard-hellinger-qe8': "log-HKS; hard; Hellinger; query expansion 8",
    'log-hard-raw-qe4': "log-HKS; hard; raw bags; query expansion 4",
    'log-dirichlet': "the default (SS-BoF t = 256) with a Dirichlet boundary",
    'log-voronoi': "the default with the mixed Voronoi mass",
    'log-idt': "the default on an intrinsic Delaunay triangulation",
    'default': "heatseek's default: log-HKS; hard quantization; V = 48; SS-BoF t = 256; Hellinger bags; query expansion 4",
}

reports = {}
for f in sorted(glob.glob(f'{out}/*-h[12]/report.json')):
    cfg, h = f.split('/')[-2].rsplit('-h', 1)
    reports.setdefault(cfg, {})[h] = json.load(open(f))

def row(rs, t):
    return next((x for x in rs if x['transformation'] == t), None)

def pct(x):
    return f"{100 * x:.2f}%"

table = []
print('| configuration | method | EER h1 | FPR@1% h1 | mAP h1 | NN h1 | EER h2 | FPR@1% h2 | mAP h2 | NN h2 |')
print('|---|---|---|---|---|---|---|---|---|---|')
order = [c for c in DESCRIBE if c in reports] + sorted(set(reports) - set(DESCRIBE))
for cfg in order:
    methods = ['ssbof', 'bof'] + (['shapedna'] if cfg == 'default' else [])
    for m in methods:
        cells, entry = [], {'configuration': cfg, 'description': DESCRIBE.get(cfg, ''), 'method': m}
        for h in ['1', '2']:
            r = reports[cfg].get(h)
            a = r and m in r['methods'] and row(r['methods'][m], 'All')
            if a:
                cells += [pct(a['eer']), f"{100 * a['fpr_at_fnr_1']:.1f}%", f"{a['map']:.3f}", f"{a['nearest_neighbour']:.3f}"]
                entry[f'half{h}'] = {k: a[k] for k in ('eer', 'fpr_at_fnr_1', 'fpr_at_fnr_01', 'map', 'nearest_neighbour', 'queries') if k in a}
            else:
                cells += [''] * 4
        label = 'Shape DNA' if m == 'shapedna' else cfg
        print(f"| {label} | {m} | " + ' | '.join(cells) + ' |')
        table.append(entry)

per_t = {}
checks = {}
if 'default' in reports and 'paper' in reports:
    for h in ['1', '2']:
        d, p = reports['default'].get(h), reports['paper'].get(h)
        if not (d and p):
            continue
        ts = [x['transformation'] for x in d['methods']['ssbof']]
        print(f"\nPer transformation, half {h} (EER):\n")
        print('| transformation | default SS-BoF | default BoF | paper SS-BoF | paper BoF | Shape DNA | default beats both |')
        print('|---|---|---|---|---|---|---|')
        rows, ok_all = [], True
        for t in ts:
            v = {
                'default_ssbof': row(d['methods']['ssbof'], t)['eer'],
                'default_bof': row(d['methods']['bof'], t)['eer'],
                'paper_ssbof': row(p['methods']['ssbof'], t)['eer'],
                'paper_bof': row(p['methods']['bof'], t)['eer'],
                'shapedna': row(d['methods']['shapedna'], t)['eer'],
            }
            ok = v['default_ssbof'] < min(v['paper_ssbof'], v['paper_bof'], v['shapedna'])
            ok_all &= ok
            print(f"| {t} | " + ' | '.join(pct(v[k]) for k in v) + f" | {'yes' if ok else 'NO'} |")
            rows.append({'transformation': t, **v, 'default_beats_both': ok})
        half = row(d['methods']['ssbof'], 'All')['eer'] <= 0.5 * row(p['methods']['ssbof'], 'All')['eer']
        print(f"\nHalf {h}: default SS-BoF beats both baselines on every row: {'yes' if ok_all else 'NO'}; "
              f"All EER at most half of the paper's: {'yes' if half else 'NO'}")
        per_t[f'half{h}'] = rows
        checks[f'half{h}'] = {'beats_both_on_every_row': ok_all, 'all_eer_at_most_half_of_paper': half}

# The selection grid (OUT/grid/NAME-sSEED-hH): SS-BoF "All" EER per
# configuration, mean over vocabulary seeds, ordered by half 1 (the half
# parameters are chosen on).
grid = {}
for f in sorted(glob.glob(f'{out}/grid/*-h[12]/report.json')):
    name, h = f.split('/')[-2].rsplit('-h', 1)
    cfg, seed = name.rsplit('-s', 1)
    r = json.load(open(f))
    a = row(r['methods']['ssbof'], 'All')
    grid.setdefault(cfg, {}).setdefault(h, {})[seed] = a['eer']
selection = []
if grid:
    print('\nSelection grid (SS-BoF "All" EER, mean over vocabulary seeds; chosen on half 1):\n')
    print('| configuration | seeds | EER h1 (mean) | EER h1 per seed | EER h2 (mean) |')
    print('|---|---|---|---|---|')
    means = []
    for cfg, hs in grid.items():
        h1, h2 = hs.get('1', {}), hs.get('2', {})
        if not h1:
            continue
        m1 = sum(h1.values()) / len(h1)
        m2 = sum(h2.values()) / len(h2) if h2 else float('nan')
        means.append((m1, cfg, h1, m2))
    for m1, cfg, h1, m2 in sorted(means):
        print(f"| {cfg} | {len(h1)} | {pct(m1)} | {' / '.join(pct(h1[k]) for k in sorted(h1))} | {pct(m2)} |")
        selection.append({'configuration': cfg, 'seeds': sorted(h1), 'eer_half1_mean': m1,
                          'eer_half1': h1, 'eer_half2_mean': m2})

if json_out:
    json.dump({'all_rows': table, 'per_transformation': per_t, 'acceptance': checks,
               'selection_grid': selection}, open(json_out, 'w'), indent=1)
