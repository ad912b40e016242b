"""Packaging: the built wheel's metadata and files, the sdist's files, the lean core importing
without extras, and the hints an installed package gives where rendering cannot work.

The sdist and the wheel are built offline from a copy of the tree by setuptools' build backend
(what ``python -m build --no-isolation`` calls). Instead of a networked install into a fresh
venv, the core is checked in a subprocess that imports from the unpacked wheel while every
installed distribution outside the core dependencies' closure (torch, SB3, matplotlib, ...) is
blocked. (``.ci/run`` runs tests from the unpacked sdist and the benchmark from a wheel
installed into a clean venv.)
"""

from __future__ import annotations

import email.parser
import importlib.metadata
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import tarfile
import zipfile
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

import vsenvs

ROOT = Path(__file__).resolve().parents[1]
CORE = {
    "numpy",
    "scipy",
    "gymnasium",
    "mujoco",
    "qpsolvers",
    "piqp",
    "opencv-python-headless",
    "dm-env",
}
EXTRAS = {"rl", "bench", "video", "ray", "dm-control", "docs", "test"}
NOT_CORE = {"torch", "stable-baselines3", "sb3-contrib", "rl-zoo3", "matplotlib", "tqdm", "ray"}

pytestmark = pytest.mark.slow


_BUILD = """
import sys
from setuptools import build_meta
out = sys.argv[1]  # build_meta rewrites sys.argv
print(build_meta.build_sdist(out))
print(build_meta.build_wheel(out))
"""


@pytest.fixture(scope="module")
def dist(tmp_path_factory) -> tuple[Path, str]:
    """The folder of the built sdist and wheel, and the build's output (its warnings)."""
    tmp = tmp_path_factory.mktemp("dist")
    scratch = shutil.ignore_patterns(
        ".venv", ".git", "build", "logs", "*.egg-info", "__pycache__", ".*_cache"
    )

    def ignore(folder: str, names: list[str]) -> set[str]:
        """The scratch folders, and the top-level results/ (not docs/results/, the record)."""
        return set(scratch(folder, names)) | ({"results"} if Path(folder) == ROOT else set())

    shutil.copytree(ROOT, tmp / "src", ignore=ignore)
    done = subprocess.run(
        [sys.executable, "-c", _BUILD, str(tmp / "dist")],
        cwd=tmp / "src",
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return tmp / "dist", done.stdout + done.stderr


@pytest.fixture(scope="module")
def wheel(dist) -> zipfile.ZipFile:
    (path,) = dist[0].glob("vsenvs-*.whl")
    return zipfile.ZipFile(path)


def test_the_build_leaves_out_no_importable_folder(dist):
    """setuptools warns of folders Python could import that ``packages`` misses; the data
    folders of benchmarks/ are listed, so there is no such warning."""
    assert "would be ignored" not in dist[1]


def test_sdist_holds_the_tests_their_helpers_the_docs_and_the_citation(dist):
    (path,) = dist[0].glob("vsenvs-*.tar.gz")
    prefix = f"vsenvs-{vsenvs.__version__}/"
    with tarfile.open(path) as archive:
        names = {name.removeprefix(prefix) for name in archive.getnames()}
    wanted = {"CITATION.cff", "LICENSE", "README.md", "pyproject.toml", "constraints.txt"}
    wanted |= {"setup.sh", ".ci/run"}  # README.md's commands, which test_readme.py reads
    for folder, pattern in (("tests", "*.py"), ("docs", "*.md"), ("benchmarks/models", "*")):
        wanted |= {
            p.relative_to(ROOT).as_posix() for p in (ROOT / folder).rglob(pattern) if p.is_file()
        }
    assert {"tests/conftest.py", "tests/env_contract.py", "docs/README.md"} <= wanted
    assert wanted <= names, sorted(wanted - names)
    assert not [name for name in names if "__pycache__" in name]


def _metadata(wheel: zipfile.ZipFile) -> email.message.Message:
    name = f"vsenvs-{vsenvs.__version__}.dist-info/METADATA"
    return email.parser.Parser().parsestr(wheel.read(name).decode())


def _requirements(metadata: email.message.Message, extra: str) -> set[Requirement]:
    """Requirements of the wheel with ``extra`` selected ("" for the core)."""
    return {
        r
        for r in map(Requirement, metadata.get_all("Requires-Dist"))
        if r.marker is None or r.marker.evaluate({"extra": extra})
    }


def test_wheel_declares_a_lean_core_the_extras_and_the_version(wheel):
    metadata = _metadata(wheel)
    assert metadata["Version"] == vsenvs.__version__
    assert metadata["License-Expression"] == "MIT"
    core = {canonicalize_name(r.name) for r in _requirements(metadata, "")}
    assert core == CORE and not core & NOT_CORE
    assert set(metadata.get_all("Provides-Extra")) == EXTRAS
    # setup.sh installs ".[test]": it must select every other extra.
    selected, todo = set(), ["test"]
    while todo:
        extra = todo.pop()
        selected.add(extra)
        for r in _requirements(metadata, extra) - _requirements(metadata, ""):
            if r.name == "vsenvs":
                todo.extend(r.extras - selected)
    assert selected == EXTRAS
    everything = set().union(*(_requirements(metadata, extra) for extra in EXTRAS))
    direct = NOT_CORE - {"torch"} | {
        "moviepy",
        "dm-control",
        "pytest",
        "ruff",
        "hypothesis",
        "mypy",
    }
    direct |= {"mkdocs", "mkdocs-material", "mkdocstrings", "mkdocs-gen-files"}
    assert direct <= {canonicalize_name(r.name) for r in everything}


def test_wheel_holds_every_package_its_data_and_the_licence(wheel):
    names = set(wheel.namelist())
    for top in ("vsenvs", "controllers", "benchmarks"):
        for init in (ROOT / top).rglob("__init__.py"):
            assert init.relative_to(ROOT).as_posix() in names
    assert {"vsenvs/py.typed", "controllers/py.typed"} <= names
    assert f"vsenvs-{vsenvs.__version__}.dist-info/licenses/LICENSE" in names
    for asset in (ROOT / "assets").rglob("*.xml"):
        assert "vsenvs/assets/" + asset.relative_to(ROOT / "assets").as_posix() in names
    for model in (ROOT / "benchmarks" / "models").rglob("*"):
        if model.is_file():
            assert model.relative_to(ROOT).as_posix() in names


def _closure(names: set[str]) -> set[str]:
    """``names`` and every distribution they need, without extras (from the installed ones)."""
    todo, seen = list(names), set()
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        for line in importlib.metadata.requires(name) or []:
            r = Requirement(line)
            if r.marker is None or r.marker.evaluate({"extra": ""}):
                todo.append(canonicalize_name(r.name))
    return seen


_CORE_SCRIPT = """
import importlib.abc, sys
blocked = set(sys.argv[1].split(","))

class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name.partition(".")[0] in blocked:
            raise ModuleNotFoundError(f"not in the core: {name}")

sys.meta_path.insert(0, Block())
import gymnasium as gym
import controllers, vsenvs, vsenvs.dm_env
for env_id in vsenvs.ENV_IDS:
    env = gym.make(env_id)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    env.close()
vsenvs.dm_env.load("vsenvs/CableRobot-v1", seed=0).reset()
print(json.dumps([vsenvs.__file__, controllers.__file__, sorted(sys.modules)]))
"""


def test_core_imports_and_makes_every_env_without_the_extras(wheel, tmp_path):
    wheel.extractall(tmp_path / "site")
    modules: dict[str, set[str]] = {}
    for module, dists in importlib.metadata.packages_distributions().items():
        for dist in dists:
            modules.setdefault(canonicalize_name(dist), set()).add(module)
    core = set().union(*(modules.get(dist, set()) for dist in _closure(CORE)))
    blocked = set().union(*modules.values()) - core - {"vsenvs", "controllers"}
    assert {"torch", "stable_baselines3", "matplotlib", "tqdm", "yaml", "dm_control"} <= blocked
    done = subprocess.run(
        [sys.executable, "-c", "import json" + _CORE_SCRIPT, ",".join(sorted(blocked))],
        cwd=tmp_path,
        env={"PYTHONPATH": str(tmp_path / "site"), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    vsenvs_file, controllers_file, loaded = json.loads(done.stdout.splitlines()[-1])
    assert Path(vsenvs_file).is_relative_to(tmp_path / "site")
    assert Path(controllers_file).is_relative_to(tmp_path / "site")
    assert "torch" not in loaded and "stable_baselines3" not in loaded


_RENDER = """
import gymnasium as gym
env = gym.make("vsenvs/CableRobot-v1", render_mode="rgb_array")
env.reset(seed=0)
env.render()
print(sorted(m for m in __import__("sys").modules if m.partition(".")[0] == "triton"))
"""


def _python(code: str, tmp_path: Path, **env: str) -> subprocess.CompletedProcess:
    """``python -c code`` in a headless environment (no display, ``MUJOCO_GL`` unset)."""
    base = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY")}
    base.pop("WAYLAND_DISPLAY", None)
    return subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        env=base | {"PYTHONPATH": os.pathsep.join([str(ROOT), env.pop("PYTHONPATH", "")])} | env,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_rendering_after_importing_mujoco_first_headless_says_what_to_do(tmp_path):
    """``import mujoco`` before ``import vsenvs`` leaves MuJoCo on GLFW: the first render is
    a RuntimeError naming MUJOCO_GL=egl, not MuJoCo's bare FatalError; imported in the
    README's order it renders."""
    done = _python("import mujoco, vsenvs" + _RENDER, tmp_path)
    assert done.returncode != 0
    assert "RuntimeError" in done.stderr and "MUJOCO_GL=egl" in done.stderr, done.stderr[-2000:]
    assert _python("import vsenvs, mujoco" + _RENDER, tmp_path).returncode == 0


def test_an_installed_triton_is_imported_before_the_first_gl_context(tmp_path):
    """Triton imported after Mesa's EGL has loaded its LLVM segfaults (CUDA builds of torch
    bring Triton): the first render imports an installed Triton first."""
    fake = tmp_path / "site" / "triton"
    fake.mkdir(parents=True)
    (fake / "__init__.py").write_text("")
    code = "import vsenvs" + _RENDER
    done = _python(code, tmp_path, PYTHONPATH=str(tmp_path / "site"))
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split("\n")[-2] == "['triton']"
    # Without Triton installed nothing is imported (the real environment has none).
    if importlib.util.find_spec("triton") is None:
        assert _python(code, tmp_path).stdout.split("\n")[-2] == "[]"
