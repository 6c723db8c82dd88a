"""The pipeline rebuilt in NumPy on dump_spectra output: HKS variants,
k-means words, soft/hard assignment, BoF and SS-BoF."""
import numpy as np
from sg import *
rng=np.random.default_rng(0)
def hks(lam,phi,times,mode='l2'):
    E=np.exp(-np.outer(lam,times))            # k x T
    H=(phi**2)@E                                 # n x T
    if mode=='l2': H=H/np.linalg.norm(H,axis=1,keepdims=True)
    elif mode=='log': H=np.log(H)
    elif mode=='logtrace': H=np.log(H/E.sum(0))   # heat-trace scaled (Sun et al.)
    elif mode=='trace': H=H/E.sum(0)
    return H
def kmeans(X,V,iters=30,seed=0):
    r=np.random.default_rng(seed)
    # k-means++
    C=[X[r.integers(len(X))]]
    d2=((X-C[0])**2).sum(1)
    for _ in range(V-1):
        C.append(X[r.choice(len(X),p=d2/d2.sum())]); d2=np.minimum(d2,((X-C[-1])**2).sum(1))
    C=np.array(C)
    for _ in range(iters):
        D=((X[:,None,:]-C[None])**2).sum(2) if len(X)*V<3e7 else cdist2(X,C)
        a=D.argmin(1)
        for v in range(V):
            m=a==v
            if m.any(): C[v]=X[m].mean(0)
    D=cdist2(X,C); a=D.argmin(1)
    size=np.array([np.sqrt(D[a==v,v].mean()) if (a==v).any() else 0 for v in range(V)])
    dist=np.sqrt(cdist2(C,C))[np.triu_indices(V,1)]
    return C,size,np.median(dist)
def cdist2(X,C):
    return np.maximum((X**2).sum(1)[:,None]-2*X@C.T+(C**2).sum(1)[None],0)
def soft(X,C,sigma):
    D=cdist2(X,C)
    if sigma<=0:
        T=np.zeros_like(D); T[np.arange(len(X)),D.argmin(1)]=1; return T
    L=-D/(2*sigma**2); L-=L.max(1,keepdims=True); T=np.exp(L); return T/T.sum(1,keepdims=True)
def build(dump,files,sigfn,V=48,rule='size',factor=2.0,ts=(1024.,),train_ids=None,samples=100000,seed=0):
    S={f:sigfn(*dump[f][:2]) for f in files}
    tr=files if train_ids is None else [files[i] for i in train_ids]
    per=max(1,samples//len(tr))
    X=np.concatenate([S[f][rng.choice(len(S[f]),min(per,len(S[f])),replace=False)] for f in tr])
    mu=X.mean(0); sd=X.std(0)
    C,size,cd=kmeans(X,V,seed=seed)
    sigma={'size':factor*np.median(size),'center':factor*cd,'hard':0}[rule]
    bof=[];ss={t:[] for t in ts}
    for f in files:
        lam,phi,_=dump[f]; T=soft(S[f],C,sigma); n=len(T)
        bof.append(T.mean(0))
        B=phi.T@T/n*2e4   # k x V   (sum a phi theta), a=A0/n
        for t in ts:
            e=np.exp(-lam*t); F=(B*e[:,None]).T@B
            ss[t].append(F[np.triu_indices(V)])
    return np.array(bof),{t:np.array(v) for t,v in ss.items()},sigma,S
def l1(A):
    return np.abs(A[:,None,:]-A[None]).sum(2)
def report(name,D,labels,H,quiet=False):
    out=[]
    for h in (1,2):
        r=evaluate(D,labels,H[h]); out.append(r)
    a1,a2=out[0]['All'],out[1]['All']
    print(f"{name:40s} h1 EER {a1['eer']*100:5.2f} fpr1 {a1['fpr1']*100:5.1f} mAP {a1['map']:.3f} NN {a1['nn']:.3f} | h2 EER {a2['eer']*100:5.2f} fpr1 {a2['fpr1']*100:5.1f} mAP {a2['map']:.3f} NN {a2['nn']:.3f}",flush=True)
    if not quiet:
        print('   h1 '+' '.join(f"{g[:6]}:{v['eer']*100:.1f}" for g,v in out[0].items()))
    return out
