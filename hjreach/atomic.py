"""The one write-then-rename of the project: every file it writes (value tubes, checkpoints,
evaluations, curves, figures, exports, tables, stage records) goes through `replacing`.

A writer writes to a temporary name in the target's own folder, and only a write that finished
is renamed onto the target (os.replace is atomic within a file system), so a run killed
mid-write leaves the old file whole and a reader never sees half a file. The temporary name
starts with "." and holds ".tmp" before the target's suffix (ignored by git and by the studies
cache's output hashes); one that a kill left behind is harmless.

It lives in hjreach because hjreach stands alone beneath the rest (its cache writes netCDF);
`core.atomic` is the name everything above imports it by.
"""

from __future__ import annotations

import contextlib
import os
import uuid
from collections.abc import Iterator
from pathlib import Path


@contextlib.contextmanager
def replacing(path: str | os.PathLike) -> Iterator[Path]:
    """A temporary path beside `path` for a library to write to (netCDF, ONNX, a figure);
    renamed onto `path` when the block ends, removed if it raises."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # the suffix stays last: libraries that infer a format from it (matplotlib, Pillow) see it
    tmp = path.with_name(f".{path.stem}.{os.getpid()}-{uuid.uuid4().hex[:8]}.tmp{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    with replacing(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path: str | os.PathLike, text: str, newline: str | None = None) -> Path:
    """`newline=""` writes the text's line ends as they are (csv's own)."""
    with replacing(path) as tmp, open(tmp, "w", newline=newline) as f:
        f.write(text)
    return Path(path)


def save_figure(fig, path: str | os.PathLike, **savefig) -> Path:
    """fig.savefig (matplotlib's, or an animation's save) through `replacing`. A path without a
    suffix gets matplotlib's own default, ".png", as fig.savefig gives it."""
    path = Path(path)
    if not path.suffix:
        path = path.with_name(path.name + ".png")
    with replacing(path) as tmp:
        (fig.savefig if hasattr(fig, "savefig") else fig.save)(tmp, **savefig)
    return path
