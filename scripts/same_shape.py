#!/usr/bin/env python3
"""The same-shape check: is a stored shape found first, and at next to no
distance, when it comes back as another file of the same surface?

For each model given, three queries go to ``POST /search`` of a running
server for each method (SS-BoF, BoF, Shape DNA):

* ``self``  the stored file itself;
* ``moved`` an OBJ copy rigidly moved (a random rotation and translation),
  uniformly scaled and with its vertices and faces permuted (full f64
  precision, so only the order and the pose differ);
* ``ply32`` a binary little-endian PLY copy with float32 coordinates (the
  rounding a format conversion brings).

A query passes when the model's own stored shape is ranked first and its
distance is at most ``--tolerance`` (default 1%) of the distance of the
nearest other shape. The models must already be stored under the names
``--name-of`` gives (by default the file's path relative to ``--root``, the
name ``heatseek ingest`` gives).

Usage:
  scripts/same_shape.py --server http://127.0.0.1:7878 --root ../shared/data \
      poses/tosca_victoria/victoria0.off poses/tosca_dog/dog0.off ...

Prints a table and exits 1 when a query fails. Standard library only (and
the heatseek client of clients/python).
"""

import argparse
import math
import os
import random
import struct
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "clients", "python"))
import heatseek  # noqa: E402


def read_off(text):
    toks = [t for line in text.splitlines() for t in line.split("#")[0].split()]
    if toks[0].upper() != "OFF":
        raise ValueError("not an OFF file")
    nv, nf = int(toks[1]), int(toks[2])
    p = 4
    verts = []
    for _ in range(nv):
        verts.append(tuple(float(x) for x in toks[p : p + 3]))
        p += 3
    faces = []
    for _ in range(nf):
        n = int(toks[p])
        faces.append(tuple(int(x) for x in toks[p + 1 : p + 1 + n]))
        p += 1 + n
    return verts, faces


def read_obj(text):
    verts, faces = [], []
    for line in text.splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "v":
            verts.append(tuple(float(x) for x in parts[1:4]))
        elif parts[0] == "f":
            idx = []
            for c in parts[1:]:
                i = int(c.split("/")[0])
                idx.append(i - 1 if i > 0 else len(verts) + i)
            faces.append(tuple(idx))
    return verts, faces


def read_mesh(path):
    with open(path, "r", encoding="utf-8", errors="replace") as f:
        text = f.read()
    if path.lower().endswith(".off"):
        return read_off(text)
    if path.lower().endswith(".obj"):
        return read_obj(text)
    raise ValueError(f"{path}: only OFF and OBJ models can be copied")


def triangles(faces):
    """Polygons as fans (the loaders do the same)."""
    out = []
    for f in faces:
        for i in range(1, len(f) - 1):
            out.append((f[0], f[i], f[i + 1]))
    return out


def random_rotation(rng):
    # a uniform random unit quaternion (Shoemake)
    u1, u2, u3 = rng.random(), rng.random(), rng.random()
    a, b = math.sqrt(1 - u1), math.sqrt(u1)
    w, x, y, z = (
        a * math.sin(2 * math.pi * u2),
        a * math.cos(2 * math.pi * u2),
        b * math.sin(2 * math.pi * u3),
        b * math.cos(2 * math.pi * u3),
    )
    return [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]


def moved_copy(verts, faces, seed):
    """Rotated, translated, scaled, vertices and faces permuted."""
    rng = random.Random(seed)
    r = random_rotation(rng)
    s = rng.uniform(0.3, 3.0)
    t = [rng.uniform(-50, 50) for _ in range(3)]
    perm = list(range(len(verts)))
    rng.shuffle(perm)  # new index of old vertex i is perm[i]
    out = [None] * len(verts)
    for i, p in enumerate(verts):
        q = [s * sum(r[a][b] * p[b] for b in range(3)) + t[a] for a in range(3)]
        out[perm[i]] = q
    tris = [tuple(perm[i] for i in f) for f in faces]
    rng.shuffle(tris)
    lines = ["# a moved, scaled and renumbered copy"]
    lines += ["v %r %r %r" % tuple(q) for q in out]
    lines += ["f %d %d %d" % (a + 1, b + 1, c + 1) for a, b, c in tris]
    return ("\n".join(lines) + "\n").encode()


def ply32_copy(verts, faces):
    """Binary little-endian PLY, float32 coordinates, the same order."""
    tris = triangles(faces)
    head = (
        "ply\nformat binary_little_endian 1.0\n"
        f"element vertex {len(verts)}\nproperty float x\nproperty float y\nproperty float z\n"
        f"element face {len(tris)}\nproperty list uchar int vertex_indices\nend_header\n"
    ).encode()
    body = bytearray()
    for p in verts:
        body += struct.pack("<3f", *p)
    for f in tris:
        body += struct.pack("<B3i", 3, *f)
    return head + bytes(body)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--server", required=True)
    ap.add_argument("--root", required=True, help="the folder the models' names are relative to")
    ap.add_argument("--tolerance", type=float, default=0.01)
    ap.add_argument("--methods", default="ssbof,bof,shapedna")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--key", default=os.environ.get("HEATSEEK_KEY"))
    ap.add_argument("models", nargs="+")
    args = ap.parse_args()
    client = heatseek.Client(args.server, key=args.key)
    rows, failed = [], 0
    for n, rel in enumerate(args.models):
        path = os.path.join(args.root, rel)
        verts, faces = read_mesh(path)
        with open(path, "rb") as f:
            own = f.read()
        base = os.path.splitext(os.path.basename(rel))[0]
        copies = [
            ("self", own, os.path.basename(rel)),
            ("moved", moved_copy(verts, triangles(faces), args.seed + n), base + "-moved.obj"),
            ("ply32", ply32_copy(verts, faces), base + "-f32.ply"),
        ]
        for method in args.methods.split(","):
            for kind, data, file_name in copies:
                res = client.search(data, k=5, method=method, filename=file_name)
                m = res.matches
                own_match = next((x for x in m if x.name == rel), None)
                other = next((x for x in m if x.name != rel), None)
                first = bool(m) and m[0].name == rel
                ratio = (
                    own_match.distance / other.distance
                    if own_match is not None and other is not None and other.distance > 0
                    else float("inf")
                )
                ok = first and ratio <= args.tolerance
                failed += not ok
                rows.append((rel, method, kind, first, ratio, other.name if other else "-", ok))
    print(f"{'model':44} {'method':9} {'copy':6} {'first':5} {'d/d_other':>10}  nearest other")
    for rel, method, kind, first, ratio, other, ok in rows:
        mark = "" if ok else "  FAIL"
        print(f"{rel:44} {method:9} {kind:6} {str(first):5} {100 * ratio:9.3f}%  {other}{mark}")
    passed = len(rows) - failed
    print(f"\n{passed}/{len(rows)} queries ranked first at ≤ {100 * args.tolerance:g}% of the nearest other shape's distance")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
