"""Protocol helpers of the screening script: labels, the --half split of
src/eval.rs (FNV-1a, split seed 1), the dumps of dump_spectra, EER/mAP/NN."""
import numpy as np, os
# The benchmark (heatseek eval --make-benchmark) and its labels.tsv.
BENCH = os.environ.get('BENCH', 'bench')
def load_labels():
    rows=[l.rstrip('\n').split('\t') for l in open(BENCH+'/labels.tsv')][1:]
    return [dict(file=r[0],cls=r[1],tr=r[2],inst=r[3],st=int(r[4])) for r in rows]
def fnv(seed,name):
    h=(0xcbf29ce484222325 ^ seed) & 0xFFFFFFFFFFFFFFFF
    for b in name.encode():
        h^=b; h=(h*0x100000001b3)&0xFFFFFFFFFFFFFFFF
    return h
def halves(labels,seed=1):
    # replicate src/eval.rs half_of; seed default must match --split-seed default
    size={}
    for l in labels: size[l['cls']]=size.get(l['cls'],0)+1
    chosen={1:set(),2:set()}
    for neg in [False,True]:
        cl=sorted([c for c,n in size.items() if (n==1)==neg], key=lambda c:(fnv(seed,c),c))
        for i,c in enumerate(cl): chosen[i%2+1].add(c)
    return {h:[i for i,l in enumerate(labels) if l['cls'] in chosen[h]] for h in (1,2)}
def load_dump(d):
    idx=[l.rstrip('\n').split('\t') for l in open(d+'/index.tsv')]
    out={}
    for i,f,n,k,nv in idx:
        n,k=int(n),int(k)
        raw=open(f'{d}/{i}.bin','rb').read()
        lam=np.frombuffer(raw[:8*k],dtype='<f8').copy()
        phi=np.frombuffer(raw[8*k:],dtype='<f4').reshape(n,k).astype(np.float64)
        out[f]=(lam,phi,int(nv))
    return out
def eer(pos,neg):
    pos=np.sort(pos); neg=np.sort(neg)
    th=np.unique(np.concatenate([pos,neg]))
    fnr=1-np.searchsorted(pos,th,side='right')/len(pos)   # positives with d>th rejected
    fpr=np.searchsorted(neg,th,side='right')/len(neg)
    i=np.argmin(np.abs(fnr-fpr)); return (fnr[i]+fpr[i])/2, fpr, fnr
def fpr_at(fpr,fnr,target=0.01):
    ok=np.where(fnr<=target)[0]; return fpr[ok[0]] if len(ok) else 1.0
def evaluate(D,labels,ids):
    """D: full distance matrix over all labels; ids: the half's label indices."""
    sub=[labels[i] for i in ids]; Dh=D[np.ix_(ids,ids)]
    size={}
    for l in sub: size[l['cls']]=size.get(l['cls'],0)+1
    pos_q=[q for q,l in enumerate(sub) if size[l['cls']]>=2]
    groups={}
    for q in pos_q:
        if sub[q]['tr']!='null': groups.setdefault(sub[q]['tr'],[]).append(q)
    groups['All']=pos_q
    res={}
    cls=np.array([l['cls'] for l in sub])
    for g,qs in groups.items():
        P=[];N=[];aps=[];nn=[]
        for q in qs:
            d=Dh[q].copy(); same=(cls==cls[q]); mask=np.arange(len(sub))!=q
            P.append(d[mask&same]); N.append(d[mask&~same])
            o=np.argsort(d[mask],kind='stable'); rel=same[mask][o]
            hits=np.cumsum(rel); prec=hits/np.arange(1,len(rel)+1)
            aps.append((prec*rel).sum()/max(rel.sum(),1)); nn.append(rel[0])
        e,fpr,fnr=eer(np.concatenate(P),np.concatenate(N))
        res[g]=dict(eer=e,fpr1=fpr_at(fpr,fnr),map=np.mean(aps),nn=np.mean(nn))
    return res
