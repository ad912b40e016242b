"""The scripts of examples/ run as documented and report what their docstrings say."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path
from types import ModuleType

import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _load(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(f"examples_{name}", EXAMPLES / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_example_is_tested():
    assert {p.stem for p in EXAMPLES.glob("*.py")} == {
        "train_on_contexts",
        "evaluate_your_policy",
        "realism_sweep",
    }


@pytest.mark.slow  # seconds to a minute: whole episodes (and training)
def test_train_on_contexts(capsys):
    results = _load("train_on_contexts").main(["--timesteps", "512", "--episodes", "1"])
    assert list(results) == ["PPO (512 steps)", "CableMFPT (gamma=400)"]
    success, error = results["CableMFPT (gamma=400)"]
    assert success == 1.0 and error < 0.01  # the law's guarantee on an unseen plant
    assert all(0.0 <= s <= 1.0 and e >= 0.0 for s, e in results.values())
    assert "| PPO (512 steps) |" in capsys.readouterr().out


@pytest.mark.slow  # seconds to a minute: whole episodes (and training)
def test_evaluate_your_policy(capsys):
    results = _load("evaluate_your_policy").main(["--episodes", "1"])
    assert set(results) == {"proportional (k=2)", "MFPT (eta=0.5)"}
    for success, mean_return, steps in results.values():
        assert success == 1.0 and mean_return < 0.0 and 1 <= steps < 300
    assert "| MFPT (eta=0.5) | 100% |" in capsys.readouterr().out


def test_evaluate_your_policy_takes_batched_observations():
    import numpy as np

    policy = _load("evaluate_your_policy").Proportional(2.0)
    action, state = policy.predict(np.array([[0.1, -1.0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0.2]]))
    assert state is None and action.shape == (2, 6) and action.dtype == np.float32
    np.testing.assert_allclose(action, [[-0.2, 1.0, 0, 0, 0, 0], [0, 0, 0, 0, 0, -0.4]])


@pytest.mark.slow  # seconds to a minute: whole episodes (and training)
def test_realism_sweep(capsys):
    module = _load("realism_sweep")
    rows = module.main(["--seeds", "1"])
    assert len(rows) == len(module.LATENCY) * len(module.DROPOUT) * len(module.NOISE)
    nominal = rows[0]
    assert nominal[:3] == (0.0, 0.0, 0.001) and nominal[3] == 1.0  # the ideal sensor succeeds
    for *_, success, steps in rows:
        assert 0.0 <= success <= 1.0 and (math.isnan(steps) if success == 0 else steps > 0)
    assert capsys.readouterr().out.count("\n") == len(rows) + 3
