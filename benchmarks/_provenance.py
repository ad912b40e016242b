"""What every result records beside itself: package versions and the git commit.

Apart from :mod:`benchmarks._evaluation` so that the benchmarks that train nothing (``pbvs``,
``cable``, ``ibvs``, ``qp``, ``speed``) do not import SB3 and torch to record them.
"""

from __future__ import annotations

import subprocess
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

__all__ = ["provenance"]


def provenance() -> dict[str, str]:
    """Package versions and the git commit, recorded beside every result."""
    out = {}
    for pkg in (
        "vsenvs",
        "mujoco",
        "gymnasium",
        "stable-baselines3",
        "torch",
        "numpy",
        "opencv-python-headless",
    ):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = "not installed"
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
            cwd=Path(__file__).parent,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        commit = "unknown"
    out["git_commit"] = commit
    return out
