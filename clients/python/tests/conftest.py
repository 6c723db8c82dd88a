"""A real `heatseek serve` on a loopback port for the client's tests, and
models written by the tests themselves (no data files in the repository).

The binary is `HEATSEEK_BIN`, or `target/debug/heatseek` of the workspace
(`cargo test` builds it).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]


def binary() -> str:
    path = os.environ.get("HEATSEEK_BIN") or str(ROOT / "target" / "debug" / "heatseek")
    if not Path(path).exists():
        raise RuntimeError(f"no heatseek binary at {path}: build it (cargo build) or set HEATSEEK_BIN")
    return path


class Server:
    """`heatseek serve` on an ephemeral port, its store in `data`."""

    def __init__(self, data: Path, env: dict | None = None):
        # (HEATSEEK_BIN names the binary; every other HEATSEEK_ variable
        # would be a configuration key to it)
        e = {k: v for k, v in os.environ.items() if k != "HEATSEEK_BIN"}
        e.update(
            {
                "HEATSEEK_LOG": "warn",
                "HEATSEEK_WORKER__AUTO_TRAIN_AFTER": "0",
                "HEATSEEK_PIPELINE__EIGENPAIRS": "120",
            }
        )
        e.update(env or {})
        self.proc = subprocess.Popen(
            [binary(), "serve", "--data", str(data), "--bind", "127.0.0.1:0"],
            stdout=subprocess.PIPE,
            stderr=sys.stderr,
            env=e,
            text=True,
        )
        line = self.proc.stdout.readline()
        prefix = "heatseek listening on "
        if not line.startswith(prefix):
            self.proc.kill()
            raise RuntimeError(f"unexpected first line {line!r}")
        self.url = line[len(prefix) :].strip()
        # keep draining stdout so that the server never blocks on it
        threading.Thread(target=self.proc.stdout.read, daemon=True).start()

    def stop(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            self.proc.kill()


@pytest.fixture
def server(tmp_path):
    s = Server(tmp_path / "data")
    yield s
    s.stop()


@pytest.fixture
def keyed_server(tmp_path):
    s = Server(
        tmp_path / "data",
        {"HEATSEEK_SERVER__ADMIN_KEY": "admin-secret", "HEATSEEK_SERVER__READ_KEY": "read-secret"},
    )
    yield s
    s.stop()


# ------------------------------------------------------------------ models


def torus(R: float = 1.0, r: float = 0.35, n: int = 40, m: int = 16):
    v = [
        (
            (R + r * math.cos(2 * math.pi * j / m)) * math.cos(2 * math.pi * i / n),
            (R + r * math.cos(2 * math.pi * j / m)) * math.sin(2 * math.pi * i / n),
            r * math.sin(2 * math.pi * j / m),
        )
        for i in range(n)
        for j in range(m)
    ]
    f = []
    for i in range(n):
        for j in range(m):
            a, b = i * m + j, ((i + 1) % n) * m + j
            c, d = ((i + 1) % n) * m + (j + 1) % m, i * m + (j + 1) % m
            f += [(a, b, c), (a, c, d)]
    return v, f


def ellipsoid(a: float = 1.0, b: float = 0.6, c: float = 0.4, n: int = 24, m: int = 16):
    v = [(0.0, 0.0, c)]
    for j in range(1, m):
        t = math.pi * j / m
        for i in range(n):
            p = 2 * math.pi * i / n
            v.append((a * math.sin(t) * math.cos(p), b * math.sin(t) * math.sin(p), c * math.cos(t)))
    v.append((0.0, 0.0, -c))
    f = []
    for i in range(n):
        f.append((0, 1 + i, 1 + (i + 1) % n))
    for j in range(m - 2):
        for i in range(n):
            a0, b0 = 1 + j * n + i, 1 + j * n + (i + 1) % n
            a1, b1 = a0 + n, b0 + n
            f += [(a0, a1, b1), (a0, b1, b0)]
    last = len(v) - 1
    base = 1 + (m - 2) * n
    for i in range(n):
        f.append((last, base + (i + 1) % n, base + i))
    return v, f


def scaled(mesh, s: float, shift=(0.0, 0.0, 0.0)):
    v, f = mesh
    return [(x * s + shift[0], y * s + shift[1], z * s + shift[2]) for x, y, z in v], f


def off(mesh) -> bytes:
    v, f = mesh
    lines = ["OFF", f"{len(v)} {len(f)} 0"]
    lines += [f"{x:.9g} {y:.9g} {z:.9g}" for x, y, z in v]
    lines += [f"3 {a} {b} {c}" for a, b, c in f]
    return ("\n".join(lines) + "\n").encode()


def obj(mesh) -> bytes:
    v, f = mesh
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in v]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in f]
    return ("\n".join(lines) + "\n").encode()


@pytest.fixture
def library(tmp_path) -> Path:
    """Two classes of three models each, in folders of their class."""
    root = tmp_path / "models"
    for k in range(3):
        (root / "ring").mkdir(parents=True, exist_ok=True)
        (root / "blob").mkdir(parents=True, exist_ok=True)
        (root / "ring" / f"ring{k}.off").write_bytes(off(scaled(torus(1.0, 0.3 + 0.02 * k), 1.0 + 0.5 * k)))
        (root / "blob" / f"blob{k}.obj").write_bytes(obj(scaled(ellipsoid(1.0, 0.6 + 0.03 * k, 0.4), 2.0 - 0.3 * k)))
    (root / "notes.txt").write_text("not a model")
    return root
