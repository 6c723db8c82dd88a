"""The heatseek HTTP API, one method per call.

Every request goes through :meth:`Client._call`, which names the OpenAPI
operation it makes (``OPERATIONS``: method and path template), so that a test
can check each call against the server's published document.
"""

from __future__ import annotations

import io
import json
import os
import sys
import time
import urllib.error
import urllib.parse
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO, Dict, Iterable, Iterator, List, Optional, Tuple, Union

from .errors import HeatseekError, error_for

#: Model files heatseek reads, by extension.
MODEL_EXTENSIONS = (".obj", ".gltf", ".glb", ".off", ".ply", ".stl")

#: The OpenAPI operations this client makes: name → (method, path template).
OPERATIONS: Dict[str, Tuple[str, str]] = {
    "upload": ("POST", "/shapes"),
    "list_shapes": ("GET", "/shapes"),
    "get_shape": ("GET", "/shapes/{id}"),
    "get_model": ("GET", "/shapes/{id}/model"),
    "delete_shape": ("DELETE", "/shapes/{id}"),
    "similar": ("GET", "/shapes/{id}/similar"),
    "search": ("POST", "/search"),
    "get_task": ("GET", "/tasks/{id}"),
    "list_tasks": ("GET", "/tasks"),
    "retrain": ("POST", "/vocabulary/retrain"),
    "vocabulary": ("GET", "/vocabulary"),
    "health": ("GET", "/health"),
}

Model = Union[str, os.PathLike, bytes, bytearray, BinaryIO, Any]


@dataclass(frozen=True)
class Match:
    """One ranked result."""

    id: int
    name: str
    distance: float
    rank: int
    thumbnail: str = ""


@dataclass(frozen=True)
class SearchResult:
    """The answer to a search: ``matches`` nearest first."""

    matches: List[Match]
    method: str
    vocabulary: Optional[int]
    took_ms: float
    query: Dict[str, Any] = field(default_factory=dict)
    #: Which ranking answered: ``{"scaled": True, "k": 25, "vocabulary": 3,
    #: "radii": "exact"}`` (``"approximate"`` for radii of a partitioned
    #: build, in large libraries), or ``scaled`` False with a ``reason``
    #: (distances are then plain L1, not "about 1 at a typical neighbour").
    ranking: Dict[str, Any] = field(default_factory=dict)
    raw: Dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def scaled(self) -> bool:
        """Whether the distances were divided by the neighbourhood radii."""
        return bool(self.ranking.get("scaled", False))

    @classmethod
    def from_json(cls, v: Dict[str, Any]) -> "SearchResult":
        return cls(
            matches=[
                Match(
                    id=m["id"],
                    name=m["name"],
                    distance=m["distance"],
                    rank=m["rank"],
                    thumbnail=m.get("thumbnail", ""),
                )
                for m in v["matches"]
            ],
            method=v["method"],
            vocabulary=v.get("vocabulary"),
            took_ms=v.get("took_ms", 0.0),
            query=v.get("query") or {},
            ranking=v.get("ranking") or {},
            raw=v,
        )


@dataclass(frozen=True)
class Task:
    """A task: an upload's ingest or a retrain. ``status`` is ``enqueued``,
    ``processing``, ``succeeded`` or ``failed``."""

    id: int
    kind: str
    status: str
    shape: Optional[int] = None
    name: Optional[str] = None
    duplicate_of: Optional[int] = None
    skipped: bool = False
    vocabulary: Optional[int] = None
    error: Optional[Dict[str, str]] = None
    attempts: int = 0
    raw: Dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def finished(self) -> bool:
        return self.status in ("succeeded", "failed")

    @classmethod
    def from_json(cls, v: Dict[str, Any]) -> "Task":
        return cls(
            id=v["id"],
            kind=v["kind"],
            status=v["status"],
            shape=v.get("shape"),
            name=v.get("name"),
            duplicate_of=v.get("duplicate_of"),
            skipped=v.get("skipped", False),
            vocabulary=v.get("vocabulary"),
            error=v.get("error"),
            attempts=v.get("attempts", 0),
            raw=v,
        )


@dataclass(frozen=True)
class Shape:
    """A stored shape (``mesh``, ``repair``, ``spectrum`` as the server
    reports them)."""

    id: int
    name: str
    format: str
    collection: Optional[str]
    created_at: str
    mesh: Dict[str, Any] = field(default_factory=dict)
    raw: Dict[str, Any] = field(default_factory=dict, repr=False)

    @classmethod
    def from_json(cls, v: Dict[str, Any]) -> "Shape":
        return cls(
            id=v["id"],
            name=v["name"],
            format=v["format"],
            collection=v.get("collection"),
            created_at=v.get("created_at", ""),
            mesh=v.get("mesh") or {},
            raw=v,
        )


def _model_bytes(model: Model) -> Tuple[bytes, Optional[str]]:
    """The bytes of a model and its file name, if it has one: a path, bytes,
    a binary file object, or a ``trimesh.Trimesh`` (exported as PLY)."""
    if isinstance(model, (bytes, bytearray)):
        return bytes(model), None
    if isinstance(model, (str, os.PathLike)):
        p = Path(model)
        return p.read_bytes(), p.name
    if hasattr(model, "read"):
        data = model.read()
        name = getattr(model, "name", None)
        return data, (Path(name).name if isinstance(name, str) else None)
    if hasattr(model, "export") and hasattr(model, "vertices") and hasattr(model, "faces"):
        # trimesh.Trimesh: binary PLY keeps the double-precision positions
        return bytes(model.export(file_type="ply")), "mesh.ply"
    raise TypeError(
        f"a model is a path, bytes, a binary file or a trimesh.Trimesh, not {type(model).__name__}"
    )


class Client:
    """A heatseek server at ``url``.

    ``key`` is the API key (``Authorization: Bearer``): the admin key for
    uploads, deletes and retraining, the read key (or the admin key) for the
    rest when the server has one; default: the ``HEATSEEK_KEY`` environment
    variable. ``timeout`` is each request's, in seconds. A ``503`` with
    ``Retry-After`` (a full compute pool, the store away) is tried again
    ``retries`` times, waiting as the server says.
    """

    def __init__(
        self,
        url: str = "http://127.0.0.1:7878",
        key: Optional[str] = None,
        timeout: float = 300.0,
        retries: int = 3,
    ):
        self.url = url.rstrip("/")
        self.key = key if key is not None else os.environ.get("HEATSEEK_KEY") or None
        self.timeout = timeout
        self.retries = retries

    # ------------------------------------------------------------------ transport

    def _call(
        self,
        operation: str,
        path_params: Optional[Dict[str, Any]] = None,
        query: Optional[Dict[str, Any]] = None,
        body: Optional[bytes] = None,
        content_type: Optional[str] = None,
        raw: bool = False,
    ) -> Any:
        method, template = OPERATIONS[operation]
        path = template.format(**{k: urllib.parse.quote(str(v), safe="") for k, v in (path_params or {}).items()})
        q = {k: ("true" if v is True else "false" if v is False else v) for k, v in (query or {}).items() if v is not None}
        url = self.url + path + ("?" + urllib.parse.urlencode(q) if q else "")
        headers = {"Accept": "application/json"}
        if self.key:
            headers["Authorization"] = f"Bearer {self.key}"
        if content_type:
            headers["Content-Type"] = content_type
        for attempt in range(self.retries + 1):
            req = urllib.request.Request(url, data=body, method=method, headers=headers)
            try:
                with urllib.request.urlopen(req, timeout=self.timeout) as r:
                    data = r.read()
                    self._observe(method, path, r.status)
                    if raw:
                        return data
                    return json.loads(data) if data else None
            except urllib.error.HTTPError as e:
                data = e.read()
                self._observe(method, path, e.code)
                err = error_for(e.code, data, e.headers.get("Retry-After"))
                if e.code == 503 and err.retry_after is not None and attempt < self.retries:
                    time.sleep(min(err.retry_after, 30.0))
                    continue
                raise err from None
            except urllib.error.URLError as e:
                raise HeatseekError(0, "unreachable", f"cannot reach {self.url}: {e.reason}") from None
        raise AssertionError("unreachable")  # the loop returns or raises

    def _observe(self, method: str, path: str, status: int) -> None:
        """Called with every answer (tests record the calls made)."""

    # ------------------------------------------------------------------ shapes

    def upload(
        self,
        model: Model,
        name: Optional[str] = None,
        wait: bool = False,
        collection: Optional[str] = None,
        on_duplicate: Optional[str] = None,
        format: Optional[str] = None,
    ) -> Task:
        """Uploads one model (a path, bytes, a file or a ``trimesh.Trimesh``);
        returns its ingest task (finished when ``wait``; its ``shape`` is the
        id the shape has or will have). ``on_duplicate``: ``keep`` (the
        default) or ``skip`` a mesh already stored."""
        data, file_name = _model_bytes(model)
        v = self._call(
            "upload",
            query={
                "name": name or file_name,
                "filename": file_name,
                "wait": wait or None,
                "collection": collection,
                "on_duplicate": on_duplicate,
                "format": format,
            },
            body=data,
            content_type="application/octet-stream",
        )
        return Task.from_json(v["task"])

    def shapes(self, page: int = 100, collection: Optional[str] = None) -> Iterator[Shape]:
        """Every stored shape in id order (read page by page)."""
        after = None
        while True:
            v = self._call("list_shapes", query={"limit": page, "after": after})
            for s in v["results"]:
                shape = Shape.from_json(s)
                if collection is None or shape.collection == collection:
                    yield shape
            after = v.get("next")
            if after is None:
                return

    def shape(self, shape_id: int) -> Shape:
        return Shape.from_json(self._call("get_shape", {"id": shape_id}))

    def model(self, shape_id: int) -> bytes:
        """The original file of a stored shape."""
        return self._call("get_model", {"id": shape_id}, raw=True)

    def delete(self, shape_id: int) -> Shape:
        """Deletes a stored shape; returns it as it was."""
        return Shape.from_json(self._call("delete_shape", {"id": shape_id})["deleted"])

    # ------------------------------------------------------------------ search

    def search(
        self,
        model: Model,
        k: int = 10,
        method: Optional[str] = None,
        collection: Optional[str] = None,
        filename: Optional[str] = None,
    ) -> SearchResult:
        """The stored shapes most like a model (not stored), nearest first.
        ``method``: ``ssbof`` (the server's default), ``bof``, ``shapedna``,
        ``extrinsic`` (the model's overall form) or ``fused``;
        ``filename`` names a model given as bytes (its extension tells the
        format when the content does not)."""
        data, file_name = _model_bytes(model)
        file_name = filename or file_name
        v = self._call(
            "search",
            query={"k": k, "method": method, "collection": collection, "filename": file_name},
            body=data,
            content_type="application/octet-stream",
        )
        return SearchResult.from_json(v)

    def similar(
        self,
        shape_id: int,
        k: int = 10,
        method: Optional[str] = None,
        collection: Optional[str] = None,
    ) -> SearchResult:
        """The stored shapes most like stored shape ``shape_id`` (itself left out)."""
        v = self._call("similar", {"id": shape_id}, query={"k": k, "method": method, "collection": collection})
        return SearchResult.from_json(v)

    # ------------------------------------------------------------------ tasks

    def task(self, task_id: int) -> Task:
        return Task.from_json(self._call("get_task", {"id": task_id}))

    def tasks(self, status: Optional[str] = None, limit: int = 100) -> List[Task]:
        """Tasks, newest first (at most ``limit``)."""
        v = self._call("list_tasks", query={"status": status, "limit": limit})
        return [Task.from_json(t) for t in v["results"]]

    def wait(self, task: Union[Task, int], timeout: float = 600.0, poll: float = 0.2) -> Task:
        """Waits until a task is finished; returns it."""
        task_id = task.id if isinstance(task, Task) else task
        deadline = time.monotonic() + timeout
        while True:
            t = self.task(task_id)
            if t.finished:
                return t
            if time.monotonic() > deadline:
                raise TimeoutError(f"task {task_id} is still {t.status} after {timeout} s")
            time.sleep(poll)

    # ------------------------------------------------------------------ vocabulary

    def retrain(
        self,
        wait: bool = False,
        words: Optional[int] = None,
        samples: Optional[int] = None,
        seed: Optional[int] = None,
    ) -> Task:
        """Trains a new vocabulary and switches to it; returns the task."""
        body = {k: v for k, v in {"words": words, "samples": samples, "seed": seed}.items() if v is not None}
        v = self._call(
            "retrain",
            query={"wait": wait or None},
            body=json.dumps(body).encode(),
            content_type="application/json",
        )
        return Task.from_json(v["task"])

    def vocabulary(self) -> Dict[str, Any]:
        return self._call("vocabulary")

    def health(self) -> Dict[str, Any]:
        return self._call("health")

    # ------------------------------------------------------------------ bulk

    def ingest(
        self,
        folder: Union[str, os.PathLike],
        collection_from_folder: bool = False,
        on_duplicate: Optional[str] = None,
        wait: bool = True,
        progress: bool = True,
    ) -> List[Task]:
        """Uploads every model file under ``folder`` (by extension, sorted),
        named by its path relative to the folder, and (with ``wait``) waits
        for every task; returns the tasks. ``collection_from_folder`` puts
        each file in the collection of its first folder."""
        root = Path(folder)
        files = sorted(p for p in root.rglob("*") if p.is_file() and p.suffix.lower() in MODEL_EXTENSIONS)
        bar = _Progress(len(files) * (2 if wait else 1), enabled=progress)
        tasks: List[Task] = []
        for p in files:
            rel = p.relative_to(root)
            collection = rel.parts[0] if collection_from_folder and len(rel.parts) > 1 else None
            tasks.append(self.upload(p, name=rel.as_posix(), collection=collection, on_duplicate=on_duplicate))
            bar.step(f"uploaded {rel}")
        if wait:
            done = []
            for t in tasks:
                done.append(self.wait(t))
                bar.step(f"{done[-1].status}: {done[-1].name}")
            tasks = done
        bar.close()
        return tasks


class _Progress:
    """tqdm's bar when it is installed, else a plain one on stderr."""

    def __init__(self, total: int, enabled: bool):
        self.bar = None
        self.total, self.n, self.enabled = total, 0, enabled and total > 0
        if self.enabled:
            try:
                from tqdm import tqdm  # type: ignore

                self.bar = tqdm(total=total, unit="step")
            except ImportError:
                self.bar = None

    def step(self, what: str) -> None:
        self.n += 1
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix_str(what[:40])
        else:
            print(f"\r[{self.n}/{self.total}] {what[:60]:<60}", end="", file=sys.stderr, flush=True)

    def close(self) -> None:
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.close()
        else:
            print(file=sys.stderr)
