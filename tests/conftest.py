"""Shared test setup: headless software rendering before anything imports MuJoCo, and SB3's
default log folder (otherwise a new ``SB3-<date>`` folder in the system temp directory
per training) inside pytest's own temporary directory."""

import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture(autouse=True, scope="session")
def _sb3_log_folder(tmp_path_factory: pytest.TempPathFactory) -> None:
    os.environ.setdefault("SB3_LOGDIR", str(tmp_path_factory.mktemp("sb3")))
