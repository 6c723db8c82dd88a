"""Screens encoding and distance variants outside the engine (docs/studies/2026-12-13-retrieval-study.md,
retrieval quality). Not the engine's numbers: a research aid.

    cargo run --release -p heatseek-ingest --example dump_spectra -- bench dump
    BENCH=bench DUMP=dump python3 scripts/screen/screen.py      # needs numpy
"""
import os
from enc import *
labels=load_labels(); H=halves(labels)
dump=load_dump(os.environ.get('DUMP', 'dump')); files=[l['file'] for l in labels]
t0=1024*1.32**np.arange(6)
def dna(f):
    lam=dump[f][0]; z=(lam<1e-9*lam[-1]).sum(); return lam[z:z+100]*2e4
DNA=np.array([dna(f) for f in files]); Ddna=np.sqrt(((DNA[:,None]-DNA[None])**2).sum(2))
def all_eer(D):
    r=[evaluate(D,labels,H[h])['All'] for h in (1,2)]
    return np.array([r[0]['eer']*100,r[1]['eer']*100])
def qe(X,m,D):
    o=np.argsort(D,1)[:,1:m+1]
    Q=(X+X[o].sum(1))/(m+1)
    return np.abs(Q[:,None,:]-X[None]).sum(2)
def hell(F): F=np.maximum(F,0); return np.sqrt(F/F.sum(1,keepdims=True))
def loc(D,k=20):
    s=np.sort(D,1)[:,1:k+1].mean(1); return D/np.sqrt(np.outer(s,s))
res={}
for seed in (0,1,2):
    bof,ss,sig,S=build(dump,files,lambda l,p:hks(l,p,t0,"log"),V=48,rule="hard",ts=(256.,),seed=seed,train_ids=H[1])
    F=ss[256.]; V=48
    X=hell(F); D=l1(X); Dq=qe(X,4,D)
    res.setdefault('default(py)',[]).append(all_eer(Dq))
    # tf-idf on words, applied to both indices of F
    df=(bof>0).mean(0); idf=np.log(1/np.maximum(df,1e-6))+1e-3
    iu=np.triu_indices(V); w2=idf[iu[0]]*idf[iu[1]]
    Xt=hell(F*w2); Dt=l1(Xt); res.setdefault('tfidf',[]).append(all_eer(qe(Xt,4,Dt)))
    Xt=hell(F*np.sqrt(w2)); Dt=l1(Xt); res.setdefault('sqrt-tfidf',[]).append(all_eer(qe(Xt,4,Dt)))
    # chi2 on (non-sqrt) normalized, with QE in that space
    P=np.maximum(F,0); P=P/P.sum(1,keepdims=True)
    o=np.argsort(l1(np.sqrt(P)),1)[:,1:5]; Q=(P+P[o].sum(1))/5
    Dc=(((Q[:,None]-P[None])**2)/(Q[:,None]+P[None]+1e-12)).sum(2)
    res.setdefault('chi2',[]).append(all_eer(Dc))
    # L2 on hellinger (true Hellinger distance)
    o=np.argsort(D,1)[:,1:5]; Q=(X+X[o].sum(1))/5
    res.setdefault('hellinger-L2',[]).append(all_eer(np.sqrt(((Q[:,None]-X[None])**2).sum(2))))
    for w in (0.05,0.1,0.25):
        res.setdefault(f'+{w} dna',[]).append(all_eer(Dq/np.median(Dq)+w*Ddna/np.median(Ddna)))
    res.setdefault('local20',[]).append(all_eer(loc(Dq)))
    res.setdefault('sym',[]).append(all_eer((Dq+Dq.T)/2))
for k,v in res.items():
    v=np.array(v); print(f'{k:14s} h1 %.2f  h2 %.2f'%tuple(v.mean(0)), v.round(1).tolist(),flush=True)
