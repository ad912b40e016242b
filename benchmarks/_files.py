"""How a benchmark writes a file: beside it, then renamed over it, never half-written.

Apart from :mod:`benchmarks.report` so that the benchmarks that train nothing (``pbvs``,
``cable``, ``ibvs``, ``speed``, ...) write their tables and plots without importing SB3.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

__all__ = ["atomic_write", "save_figure", "write_text"]


@contextlib.contextmanager
def atomic_write(path: Path) -> Iterator[Path]:
    """A temporary path beside ``path``, renamed to it once written: no half-written file."""
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_text(path: Path, text: str) -> None:
    """``path.write_text(text)``, atomically."""
    with atomic_write(path) as tmp:
        tmp.write_text(text)


def save_figure(fig: Any, path: Path, dpi: int) -> None:
    """Lay out a Matplotlib figure, save it to ``path`` (atomically, PNG) and close it."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    with atomic_write(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format=path.suffix.removeprefix(".") or "png")
    plt.close(fig)
