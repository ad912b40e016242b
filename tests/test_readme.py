"""The README's quick start runs as written (docs that lag the code are a bug)."""

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parent.parent / "README.md"


def test_quick_start_runs_and_succeeds():
    (block,) = re.findall(r"```python\n(.*?)```", README.read_text(), re.S)
    namespace: dict = {}
    exec(compile(block, "README.md", "exec"), namespace)  # noqa: S102
    assert namespace["info"]["is_success"]


def test_readme_gives_the_two_commands_ci_runs():
    text = README.read_text()
    ci = (README.parent / ".ci" / "run").read_text()
    assert "bash setup.sh && .venv/bin/python -m benchmarks compare" in text
    test_command = "bash setup.sh && .venv/bin/python -m pytest -n 2"
    assert test_command in text and test_command in ci


def test_the_other_python_examples_run():
    """The ``py`` blocks: the bring-your-own-policy module and the dm_env example."""
    import gymnasium as gym

    blocks = re.findall(r"```py\n(.*?)```", README.read_text(), re.S)
    assert len(blocks) >= 2
    for block in blocks:
        namespace: dict = {}
        exec(compile(block, "README.md", "exec"), namespace)  # noqa: S102
        if "make" in namespace:  # a --policy factory: it must give a working policy
            env = gym.make("vsenvs/CableRobot-v1")
            observation, _ = env.reset(seed=0)
            action, _ = namespace["make"](env).predict(observation)
            assert env.action_space.contains(action)


def test_the_environment_table_is_the_catalog():
    from vsenvs.catalog import environment_table

    assert environment_table() in README.read_text(), (
        "README's environment table differs from vsenvs/catalog.py: paste "
        "vsenvs.catalog.environment_table()"
    )


def test_every_generated_result_block_is_its_source(tmp_path):
    """README.md and docs/ show results only as generated blocks of the benchmarks' committed
    output (docs/results/): ``python -m benchmarks results`` rewrites them, and a hand-typed
    change to one fails here."""
    from benchmarks import results

    stale = [p.name for p in results.documents() if results.rendered(p) != p.read_text()]
    assert not stale, f"stale generated blocks in {stale}: run python -m benchmarks results"
    summary = results.RESULTS / "summary.md"
    assert summary.read_text() == results.rendered_summary(), "run python -m benchmarks results"
    (tmp_path / "r.md").write_text("# A\n\n## Table 1 (x)\n\n| a |\n\n## Next\n\nno\n")
    block = '<!-- generated: r.md "Table 1" -->\nold\n<!-- end generated -->'
    assert "| a |\n<!-- end" in results.render(block, tmp_path)
    with pytest.raises(ValueError, match="no heading"):
        results.render(block.replace("Table 1", "Table 2"), tmp_path)
    with pytest.raises(ValueError, match="missing.md"):
        results.render(block.replace("r.md", "missing.md"), tmp_path)
