"""The Python client against the real server: the quick start, every kind of
model input, typed errors, keys, and every call an operation of the
server's OpenAPI document (which a standard validator accepts)."""

from __future__ import annotations

import io
import json
import re
import urllib.request

import pytest

import heatseek
from conftest import off, obj, scaled, torus


class Recording(heatseek.Client):
    """A client that records the (method, path) of every call it makes."""

    calls: list = []

    def _observe(self, method, path, status):
        Recording.calls.append((method, path))


def test_quick_start_ingest_a_folder_then_search_by_file_and_by_id(server, library, tmp_path):
    client = Recording(server.url)
    tasks = client.ingest(library, collection_from_folder=True, progress=False)
    assert [t.status for t in tasks] == ["succeeded"] * 6
    assert sorted(t.name for t in tasks) == sorted(
        [f"blob/blob{k}.obj" for k in range(3)] + [f"ring/ring{k}.off" for k in range(3)]
    )
    trained = client.retrain(wait=True, words=16)
    assert trained.status == "succeeded" and trained.vocabulary is not None
    query = tmp_path / "query.off"
    query.write_bytes(off(scaled(torus(1.0, 0.31), 1.7, (3.0, 0.0, 0.0))))
    result = client.search(query, k=3)
    assert result.method == "ssbof" and result.vocabulary == trained.vocabulary
    # the switch computed the new vocabulary's radii before it answered
    assert result.scaled and result.ranking == {
        "scaled": True, "k": 25, "vocabulary": trained.vocabulary, "radii": "exact"
    }, result.ranking
    assert [m.rank for m in result.matches] == [1, 2, 3]
    assert all(isinstance(m.id, int) and m.distance >= 0 for m in result.matches)
    assert all(m.name.startswith("ring/") for m in result.matches), result.matches
    distances = [m.distance for m in result.matches]
    assert distances == sorted(distances)
    first = result.matches[0]
    by_id = client.similar(first.id, k=2, method="shapedna")
    assert by_id.method == "shapedna" and first.id not in [m.id for m in by_id.matches]
    assert not by_id.scaled and "Shape DNA" in by_id.ranking["reason"]
    shapes = list(client.shapes(page=4))
    assert len(shapes) == 6 and {s.collection for s in shapes} == {"ring", "blob"}
    assert client.shape(first.id).name == first.name
    # collection filter
    only = client.search(query, k=6, collection="blob")
    assert {m.name.split("/")[0] for m in only.matches} == {"blob"}


def test_a_model_as_a_path_bytes_a_file_or_a_trimesh_object(server, tmp_path):
    client = Recording(server.url)
    mesh = torus(1.0, 0.3)
    path = tmp_path / "t.obj"
    path.write_bytes(obj(mesh))

    class FakeTrimesh:
        """What the client reads of a trimesh.Trimesh: vertices, faces, export."""

        vertices = mesh[0]
        faces = mesh[1]

        def export(self, file_type):
            assert file_type == "ply"
            v, f = mesh
            head = f"ply\nformat ascii 1.0\nelement vertex {len(v)}\nproperty float x\nproperty float y\nproperty float z\nelement face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n"
            body = "".join(f"{x} {y} {z}\n" for x, y, z in v) + "".join(f"3 {a} {b} {c}\n" for a, b, c in f)
            return (head + body).encode()

    with open(path, "rb") as fh:
        inputs = [path, str(path), obj(mesh), fh, FakeTrimesh()]
        tasks = [client.upload(m, name=f"m{i}", wait=True) for i, m in enumerate(inputs)]
    assert [t.status for t in tasks] == ["succeeded"] * 5, [t.error for t in tasks]
    assert len({t.shape for t in tasks}) == 5
    # the same mesh each time: every later upload names the first as its duplicate
    assert all(t.duplicate_of == tasks[0].shape for t in tasks[1:])
    skipped = client.upload(obj(mesh), name="again", wait=True, on_duplicate="skip")
    assert skipped.skipped and skipped.shape is None
    deleted = client.delete(tasks[1].shape)
    assert deleted.id == tasks[1].shape
    with pytest.raises(heatseek.NotFound):
        client.shape(tasks[1].shape)
    assert client.model(tasks[0].shape) == obj(mesh)
    assert client.task(tasks[0].id).status == "succeeded"
    assert any(t.id == tasks[0].id for t in client.tasks(status="succeeded"))


def test_errors_are_typed_and_carry_the_servers_code(server):
    client = Recording(server.url)
    with pytest.raises(heatseek.NotFound) as e:
        client.task(987654)
    assert e.value.status == 404 and e.value.code == "task_not_found"
    with pytest.raises(heatseek.InvalidModel) as e:
        client.upload(b"OFF\n3 1 0\n0 0 0\n", name="broken.off")
    assert e.value.status == 422 and e.value.code == "truncated_file", e.value
    with pytest.raises(heatseek.UnsupportedFormat):
        client.upload(b"\x00\x01 not a model", name="x.dwg")
    with pytest.raises(heatseek.Conflict) as e:
        client.search(off(torus()), k=1)
    assert e.value.code == "no_vocabulary"
    with pytest.raises(heatseek.BadRequest) as e:
        client.search(off(torus()), k=1, method="magic")
    assert e.value.code == "unknown_method"
    with pytest.raises(heatseek.HeatseekError) as e:
        heatseek.Client("http://127.0.0.1:9", timeout=2).health()
    assert e.value.status == 0 and e.value.code == "unreachable"


def test_keys_from_the_argument_or_heatseek_key(keyed_server, monkeypatch):
    monkeypatch.delenv("HEATSEEK_KEY", raising=False)
    with pytest.raises(heatseek.Unauthorized) as e:
        Recording(keyed_server.url).upload(off(torus()), name="t.off")
    assert e.value.status == 401 and e.value.code == "missing_key"
    with pytest.raises(heatseek.Unauthorized) as e:
        Recording(keyed_server.url, key="read-secret").upload(off(torus()), name="t.off")
    assert e.value.status == 403 and e.value.code == "invalid_key"
    admin = Recording(keyed_server.url, key="admin-secret")
    assert admin.upload(off(torus()), name="t.off", wait=True).status == "succeeded"
    monkeypatch.setenv("HEATSEEK_KEY", "read-secret")
    reader = Recording(keyed_server.url)
    assert reader.key == "read-secret"
    assert [s.name for s in reader.shapes()] == ["t.off"]


def fetch_document(url):
    with urllib.request.urlopen(url + "/openapi.json") as r:
        return json.loads(r.read())


def test_the_served_document_is_valid_openapi_3_1(server):
    from openapi_spec_validator import validate

    doc = fetch_document(server.url)
    assert doc["openapi"].startswith("3.1")
    validate(doc)  # raises on an invalid document


def template_matches(template: str, path: str) -> bool:
    pattern = "^" + re.sub(r"\\{[^}]+\\}", "[^/]+", re.escape(template)) + "$"
    return re.match(pattern, path) is not None


def test_every_client_call_is_an_operation_of_the_document(server):
    doc = fetch_document(server.url)
    documented = {(m.upper(), p) for p, ops in doc["paths"].items() for m in ops if m != "parameters"}
    for name, (method, template) in heatseek.OPERATIONS.items():
        assert (method, template) in documented, f"{name}: {method} {template} is not in the document"
    # and every call the other tests made went to one of them
    assert Recording.calls, "the other tests ran first"
    for method, path in Recording.calls:
        assert any(m == method and template_matches(t, path) for m, t in documented), (method, path)
