#!/usr/bin/env python3
"""Times `heatseek bench eigen` against the Python reference (SciPy eigsh,
one BLAS thread) on the same meshes, side by side in one run, and checks that
the eigenvalues agree.

    python3 scripts/bench_vs_reference.py [--k 200] [--threads 1,2] MESH...

Needs the reference's virtual environment (see
../shared/tools/reference/README.md); set REF_PY to its python (default
/tmp/refvenv/bin/python) and HEATSEEK to the binary (default
target/release/heatseek). Prints a Markdown table."""
import argparse, json, os, subprocess, sys, tempfile

import numpy as np

here = os.path.dirname(os.path.abspath(__file__))
REF = os.path.join(here, "..", "..", "shared", "tools", "reference", "shapegoogle_ref.py")
REF_PY = os.environ.get("REF_PY", "/tmp/refvenv/bin/python")
HEATSEEK = os.environ.get("HEATSEEK", os.path.join(here, "..", "target", "release", "heatseek"))


def peak_rss_mb(stderr):
    for line in stderr.splitlines():
        if "Maximum resident" in line:
            return int(line.split(":")[-1]) / 1024
    return float("nan")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("meshes", nargs="+")
    ap.add_argument("--k", type=int, default=200)
    ap.add_argument("--threads", default="1,2")
    a = ap.parse_args()
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    threads = [int(t) for t in a.threads.split(",")]
    print("| mesh | n | k | " + " | ".join(f"heatseek {t} thr s" for t in threads)
          + " | SciPy s | ratio (1 thr) | max rel. λ diff | residual | orthonormality | inertia | peak RSS MB |")
    print("|---" * (9 + len(threads)) + "|")
    for mesh in a.meshes:
        with tempfile.TemporaryDirectory() as tmp:
            out = os.path.join(tmp, "ref.npz")
            p = subprocess.run([REF_PY, REF, "eigen", mesh, "--k", str(a.k), "--out", out],
                               env=env, capture_output=True, text=True, check=True)
            t_ref = float(p.stdout.strip().splitlines()[-1].split("time=")[1].split("s")[0])
            ref = np.load(out)["evals"]
        runs = {}
        for t in threads:
            q = subprocess.run(["/usr/bin/time", "-v", HEATSEEK, "bench", "eigen", mesh, "--k", str(a.k),
                                "--threads", str(t), "--json", "--repeat", "3"], capture_output=True, text=True)
            if q.returncode not in (0, 1):
                sys.exit(q.stderr)
            runs[t] = (json.loads(q.stdout.strip().splitlines()[-1]), peak_rss_mb(q.stderr))
        j, rss = runs[threads[0]]
        ours = np.array(j["eigenvalues"])
        nz = np.abs(ref) > 1e-8 * np.abs(ref).max()
        rel = float((np.abs(ours[nz] - ref[nz]) / np.abs(ref[nz])).max())
        times = " | ".join(f"{runs[t][0]['total_s']:.2f}" for t in threads)
        print(f"| {os.path.basename(mesh)} | {j['n']} | {j['k']} | {times} | {t_ref:.2f} | "
              f"{j['total_s'] / t_ref:.2f} | {rel:.1e} | {j['residual']:.1e} | {j['orthonormality']:.1e} | "
              f"{j['inertia_below']}/{j['computed_below']} | {rss:.0f} |", flush=True)


if __name__ == "__main__":
    main()
