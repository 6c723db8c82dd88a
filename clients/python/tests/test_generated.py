"""A client generated from the served document by a common generator
(openapi-python-client) runs a search against the real server.

The generator makes one branch per media type of a binary body and keeps the
last; it reads `model/gltf+json` as JSON, so every model media type is
mapped to `application/octet-stream` for it (its `content_type_overrides`),
and the format is passed as `format=` (which decides over the Content-Type).
"""

from __future__ import annotations

import importlib
import json
import subprocess
import sys
import urllib.request
from pathlib import Path

import heatseek
from conftest import off, scaled, torus

MODEL_TYPES = ["model/obj", "model/gltf+json", "model/gltf-binary", "model/off", "model/ply",
               "model/stl", "application/sla", "text/plain"]


def test_a_generated_client_searches(server, tmp_path):
    with urllib.request.urlopen(server.url + "/openapi.json") as r:
        (tmp_path / "openapi.json").write_bytes(r.read())
    config = tmp_path / "config.yaml"
    config.write_text("content_type_overrides:\n" + "".join(f"  {t}: application/octet-stream\n" for t in MODEL_TYPES))
    out = tmp_path / "generated" / "heatseek_generated"
    generator = Path(sys.executable).parent / "openapi-python-client"
    subprocess.run(
        [str(generator), "generate", "--path", str(tmp_path / "openapi.json"), "--meta", "none",
         "--output-path", str(out), "--config", str(config)],
        check=True,
        capture_output=True,
    )
    sys.path.insert(0, str(out.parent))
    try:
        gen = importlib.import_module("heatseek_generated")
        search = importlib.import_module("heatseek_generated.api.search.search")
        types = importlib.import_module("heatseek_generated.types")
        # a library of three shapes, through the hand-written client
        ours = heatseek.Client(server.url)
        for k in range(3):
            ours.upload(off(scaled(torus(1.0, 0.3 + 0.05 * k), 1.0 + k)), name=f"ring{k}.off", wait=True)
        client = gen.Client(base_url=server.url, timeout=120.0)
        body = types.File(payload=off(torus(1.0, 0.31)), file_name="q.off", mime_type="application/octet-stream")
        answer = search.sync(client=client, body=body, k=2, method="shapedna", format_="off")
        assert answer.method == "shapedna", answer
        assert [m.rank for m in answer.matches] == [1, 2]
        assert answer.matches[0].name.startswith("ring")
    finally:
        sys.path.remove(str(out.parent))
