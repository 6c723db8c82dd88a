"""heatseek: search a library of 3D shapes by example, from Python.

    import heatseek
    client = heatseek.Client("http://127.0.0.1:7878")
    client.ingest("models/")
    for m in client.search("query.obj", k=5).matches:
        print(m.rank, m.name, m.distance)
"""

from .client import MODEL_EXTENSIONS, OPERATIONS, Client, Match, SearchResult, Shape, Task
from .errors import (
    BadRequest,
    Busy,
    Conflict,
    HeatseekError,
    InvalidModel,
    NotFound,
    ServerError,
    TooLarge,
    Unauthorized,
    Unavailable,
    UnsupportedFormat,
)

__all__ = [
    "Client",
    "Match",
    "SearchResult",
    "Shape",
    "Task",
    "OPERATIONS",
    "MODEL_EXTENSIONS",
    "HeatseekError",
    "BadRequest",
    "Unauthorized",
    "NotFound",
    "Conflict",
    "TooLarge",
    "UnsupportedFormat",
    "InvalidModel",
    "Busy",
    "Unavailable",
    "ServerError",
]
__version__ = "0.1.0"
