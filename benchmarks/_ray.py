"""Running calls as Ray tasks on a cluster (``compare --ray``, ``train --ray``).

Uploaded to the cluster: the packages vsenvs, controllers and benchmarks (the shipped agents
included, no plots) and any other top-level modules named; the calls and what they return
travel pickled (Ray's object store): use a cluster you trust.
"""

from __future__ import annotations

import importlib.util
import os
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import TypeVar

__all__ = ["PACKAGES", "module_paths", "ray_map", "search_path"]

T = TypeVar("T")
R = TypeVar("R")

#: The project's packages, uploaded with every run.
PACKAGES = ("benchmarks", "controllers", "vsenvs")
_EXCLUDES = ["__pycache__", "*.png", "*.pyc"]


def ray_map(
    function: Callable[[T], R], items: Iterable[T], address: str, modules: Iterable[str] = ()
) -> Iterator[tuple[int, R]]:
    """``(index, function(item))`` for every item, each call one Ray task on the cluster at
    ``address`` (``"local"`` starts one here), in the order they finish. Closing the
    generator early cancels the pending tasks and shuts Ray down."""
    import ray  # optional: pip install "vsenvs[ray]"

    uploads = module_paths({*PACKAGES, *modules})
    ray.init(address=address, runtime_env={"py_modules": uploads, "excludes": _EXCLUDES})
    task = ray.remote(function)
    pending = {task.remote(item): n for n, item in enumerate(items)}
    try:
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            yield pending.pop(done[0]), ray.get(done[0])
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
        ray.shutdown()


def module_paths(names: Iterable[str]) -> list[str]:
    """Folders (or files) of the top-level modules ``names``, for Ray's ``py_modules``."""
    paths = []
    for name in sorted(set(names)):
        spec = importlib.util.find_spec(name)
        if spec is None or spec.origin is None:
            raise ModuleNotFoundError(f"no module named {name!r} to upload to the cluster")
        locations = spec.submodule_search_locations
        paths.append(str(Path(spec.origin).parent if locations else Path(spec.origin)))
    return paths


def search_path() -> str:
    """``PYTHONPATH`` under which a subprocess imports the project's packages from where this
    process has them (a Ray worker holds them in per-package upload folders)."""
    folders = dict.fromkeys(str(Path(module_paths([name])[0]).parent) for name in PACKAGES)
    rest = os.environ.get("PYTHONPATH", "")
    return os.pathsep.join([*folders, *([rest] if rest else [])])
