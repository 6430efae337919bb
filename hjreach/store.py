"""Content-addressed cache of solved value tubes on disk (netCDF, compressed).

The key is a hash of every input that changes the numbers (`solver.solve_config`); the file
also stores a hash of its own contents, checked on every load, so a truncated or altered file
is reported by name and never used. Files are written under a temporary name and renamed into
place, so concurrent writers of one key each leave a complete file.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import sys
import time
from pathlib import Path

import numpy as np
import xarray as xr

from hjreach.atomic import replacing
from hjreach.solver import SolverSettings, solve, solve_config

ENGINE = "h5netcdf"


class CacheError(RuntimeError):
    pass


def cache_dir(path=None) -> Path:
    """`path`, else $HJREACH_CACHE, else ./cache/hjreach."""
    return Path(path or os.environ.get("HJREACH_CACHE") or Path.cwd() / "cache" / "hjreach")


def key_of(config: dict) -> str:
    blob = json.dumps(config, sort_keys=True, separators=(",", ":")).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def content_hash(ds: xr.Dataset) -> str:
    h = hashlib.sha256(ds.attrs["config"].encode())
    for name in sorted(ds.variables):
        arr = np.ascontiguousarray(ds[name].values)
        h.update(name.encode())
        h.update(str(arr.dtype).encode())
        h.update(arr.tobytes())
    return h.hexdigest()


KEY = re.compile(r"[0-9a-f]{16}")


def path_of(key: str, directory=None) -> Path:
    if not KEY.fullmatch(key):  # a key names a file in the cache, never a path elsewhere
        raise CacheError(f"{key!r} is not a cache key (16 hex digits; `python -m hjreach ls`)")
    return cache_dir(directory) / f"{key}.nc"


def save(ds: xr.Dataset, directory=None) -> Path:
    config = json.loads(ds.attrs["config"])
    key = key_of(config)
    out = path_of(key, directory)
    out.parent.mkdir(parents=True, exist_ok=True)
    ds = ds.copy()
    ds.attrs["key"] = key
    ds.attrs["content_hash"] = content_hash(ds)
    with replacing(out) as tmp:
        ds.to_netcdf(tmp, engine=ENGINE, encoding={"value": {"zlib": True, "complevel": 4}})
    return out


def load(key_or_path, directory=None) -> xr.Dataset:
    path = Path(key_or_path)
    if path.suffix != ".nc":
        path = path_of(str(key_or_path), directory)
    if not path.exists():
        raise CacheError(f"no cached solution {path.stem!r} in {path.parent}")
    try:
        with xr.open_dataset(path, engine=ENGINE) as ds:
            ds = ds.load()
    except Exception as exc:  # h5py raises several types for truncated or garbled files
        raise CacheError(f"{path}: unreadable ({type(exc).__name__}: {exc})") from exc
    stored = ds.attrs.get("content_hash")
    if stored is None or stored != content_hash(ds):
        raise CacheError(f"{path}: content hash mismatch (file altered or corrupted)")
    if ds.attrs.get("key") != path.stem or key_of(json.loads(ds.attrs["config"])) != path.stem:
        raise CacheError(f"{path}: its config does not hash to its name")
    return ds


def cached_solve(
    game,
    grid,
    times,
    target=None,
    settings: SolverSettings = SolverSettings(),
    directory=None,
    progress: bool = True,
    avoid=None,
) -> tuple[xr.Dataset, str, bool]:
    """(solution, key, hit): the cached solution if present and intact, else solve and store.
    `avoid`: a set to stay out of (a reach-avoid solve, `hjreach.solver.solve`)."""
    target = game.default_target() if target is None else target
    times = np.asarray(times, np.float64)
    key = key_of(solve_config(game, grid, target, times, settings, avoid))
    path = path_of(key, directory)
    if path.exists():
        try:
            return load(key, directory), key, True
        except CacheError as exc:  # derived data: keep the bad file for a look, solve again
            try:
                aside = move_aside(path).name
            except OSError:  # another process moved it first
                aside = "(moved by another process)"
            sys.stderr.write(f"hjreach: {exc}; moved to {aside}, solving again\n")
    ds = solve(game, grid, times, target, settings, progress=progress, avoid=avoid)
    save(ds, directory)
    return load(key, directory), key, False


def move_aside(path: Path) -> Path:
    """Rename a broken cache file out of the cache's way (kept beside it, never loaded)."""
    stamp = f"{time.strftime('%Y%m%dT%H%M%S')}-{os.getpid()}"
    aside = path.with_name(f".{path.stem}.corrupt-{stamp}")
    os.replace(path, aside)
    return aside


def entries(directory=None) -> list[Path]:
    d = cache_dir(directory)
    # a write in progress (or one a kill cut short) is a hidden temporary (hjreach.atomic)
    return sorted(p for p in d.glob("*.nc") if not p.name.startswith(".")) if d.exists() else []


def remove(key: str, directory=None) -> Path:
    path = path_of(key, directory)
    if not path.exists():
        raise CacheError(f"no cached solution {key!r} in {path.parent}")
    path.unlink()
    return path


def verify(directory=None) -> list[tuple[str, str | None]]:
    """(key, None) for each intact file, (key, message) for each broken one."""
    out = []
    for path in entries(directory):
        try:
            load(path)
            out.append((path.stem, None))
        except CacheError as exc:
            out.append((path.stem, str(exc)))
    return out
