"""``python -m benchmarks results`` draws one held-out plot per task, against the context
feature its declaration names, and links it under the task's table."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from benchmarks import results
from vsenvs.catalog import DECLARATIONS, resolve
from vsenvs.contexts import HAND_EYE_ANGLE, INTRINSICS_ERROR_PERCENT, PULLEY_RADIUS_B_MM

PNG = b"\x89PNG\r\n\x1a\n"
PBVS, CABLE_TRACKING = "vsenvs/PBVSArm-v1", "vsenvs/CableRobotTracking-v1"
IBVS, IBVS_GOAL = "vsenvs/IBVS3D-v1", "vsenvs/IBVS3DGoal-v1"
CONTEXTS = {
    PBVS: {"hand_eye_alpha": 0.09, "hand_eye_beta": 0.27, "hand_eye_gamma": 0.09},
    CABLE_TRACKING: {"pulley_radius_A": 0.008, "pulley_radius_B": 0.010, "pulley_radius_C": 0.012},
    IBVS: {"intrinsics_error": 0.02, "depth_noise": 0.01},
}
CONTEXTS[IBVS_GOAL] = CONTEXTS[IBVS]


def _rotation(axis: str, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
    R = np.eye(3)
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R


@pytest.mark.parametrize("angles", [(0.0, 0.5, 0.0), (0.3, 0.2, 0.1), (0.7, 0.6, 0.75)])
def test_the_hand_eye_angle_is_the_angle_of_the_rotation_the_env_builds(angles):
    alpha, beta, gamma = angles
    R = _rotation("x", gamma) @ _rotation("y", beta) @ _rotation("z", alpha)  # docs/contexts.md
    expected = np.degrees(np.arccos((np.trace(R) - 1.0) / 2.0))
    context = {"hand_eye_alpha": alpha, "hand_eye_beta": beta, "hand_eye_gamma": gamma}
    assert HAND_EYE_ANGLE(context) == pytest.approx(expected, abs=1e-9)
    if np.count_nonzero(angles) > 1:  # not the norm of the Euler angles
        assert abs(HAND_EYE_ANGLE(context) - np.degrees(np.linalg.norm(angles))) > 0.1


def test_the_other_features_are_in_their_units_and_a_missing_one_is_named():
    assert PULLEY_RADIUS_B_MM(CONTEXTS[CABLE_TRACKING]) == pytest.approx(10.0)
    assert INTRINSICS_ERROR_PERCENT(CONTEXTS[IBVS]) == pytest.approx(2.0)
    with pytest.raises(ValueError, match=r"\['hand_eye_beta', 'hand_eye_gamma'\]"):
        HAND_EYE_ANGLE({"hand_eye_alpha": 0.1})


def test_every_task_names_a_key_feature_the_committed_episodes_have():
    tasks = {d.id for d in DECLARATIONS.values() if d.task_of is None}
    assert all(DECLARATIONS[t].key_feature for t in tasks)
    compare = json.loads((results.RESULTS / "compare.json").read_text())
    plotted = results.heldout_points(compare)  # raises if a context lacks a needed feature
    assert set(plotted) == {e["env_id"] for e in compare["episodes"]} & tasks
    for task_id in plotted:
        assert results.plot_path(task_id).read_bytes().startswith(PNG), task_id


def _episode(env_id, policy, condition, seed, success, context=True):
    tracking = DECLARATIONS[env_id].task.kind == "tracking"
    record = {
        "env_id": env_id,
        "policy": policy,
        "condition": condition,
        "seed": seed,
        "success": success,
        "time_to_tolerance": None if tracking or not success else 2.0 + seed,
        "final_error": 0.001 * (seed + 1) if success else 0.05,
    }
    if context:
        record["context"] = dict(
            CONTEXTS[env_id], **({"hand_eye_beta": 0.1 * seed} if env_id == PBVS else {})
        )
    return record


def _compare(episodes):
    return {"protocol": {"held_out": [0, 1, 2]}, "episodes": episodes}


def _folder(tmp_path: Path, compare: dict) -> Path:
    """A root with README.md holding the summary's block, and docs/results/compare.json."""
    out = tmp_path / "docs" / "results"
    out.mkdir(parents=True)
    (out / "compare.json").write_text(json.dumps(compare))
    block = '<!-- generated: docs/results/summary.md "Held-out plants" -->\n<!-- end generated -->'
    (tmp_path / "README.md").write_text(f"# R\n\n{block}\n")
    return out


def _runs():
    episodes = []
    for env_id, policies in {
        PBVS: ("law", "agent"),
        CABLE_TRACKING: ("law",),
        IBVS: ("law",),
        IBVS_GOAL: ("agent",),
    }.items():
        for policy in policies:
            episodes.append(_episode(env_id, policy, "nominal", 0, True))
            for seed in range(3):
                fails = policy == "agent" and seed == 2 or env_id == CABLE_TRACKING and seed == 0
                episodes.append(_episode(env_id, policy, results.HELD_OUT, seed, not fails))
    return episodes


def test_results_draws_one_png_per_task_and_links_it_from_readme_and_summary(tmp_path):
    out = _folder(tmp_path, _compare(_runs()))
    stale = results.refresh(False, out, tmp_path)
    names = {p.name for p in out.glob("*.png")}
    assert names == {
        "heldout_PBVSArm-v1.png",
        "heldout_CableRobotTracking-v1.png",
        "heldout_IBVS3D-v1.png",
    }
    assert all((out / n).read_bytes().startswith(PNG) for n in names)
    assert {p.name for p in stale} == names | {"summary.md", "README.md"}
    summary, readme = (out / "summary.md").read_text(), (tmp_path / "README.md").read_text()
    for name in names:  # relative to each document: both resolve
        assert f"]({name})" in summary and f"](docs/results/{name})" in readme
    assert "drawn in the plot of vsenvs/IBVS3D-v1" in summary
    assert results.refresh(True, out, tmp_path) == []
    (out / "heldout_IBVS3D-v1.png").unlink()
    assert results.refresh(True, out, tmp_path) == [Path("docs/results/heldout_IBVS3D-v1.png")]


def test_the_points_mark_failures_and_fold_a_goal_variant_into_its_task():
    points = results.heldout_points(_compare(_runs()))
    agent = points[PBVS]["agent"]
    assert [x for x, _, _ in agent] == pytest.approx(
        [HAND_EYE_ANGLE(_episode(PBVS, "agent", "", s, True)["context"]) for s in range(3)]
    )
    assert [(y, ok) for _, y, ok in agent] == [(2.0, True), (3.0, True), (None, False)]
    # A tracking task's failure keeps its error at the end.
    assert points[CABLE_TRACKING]["law"][0][1:] == (0.05, False)
    assert points[CABLE_TRACKING]["law"][0][0] == pytest.approx(10.0)
    assert set(points[IBVS]) == {"law", "agent (IBVS3DGoal-v1)"}


def test_a_missing_context_is_a_clear_message_not_a_traceback(tmp_path, monkeypatch, capsys):
    episodes = _runs()
    episodes[3] = _episode(PBVS, "law", results.HELD_OUT, 2, True, context=False)
    out = _folder(tmp_path, _compare(episodes))
    with pytest.raises(ValueError, match="PBVSArm-v1, 'law', seed 2 has no context"):
        results.refresh(False, out, tmp_path)
    monkeypatch.setattr(results, "RESULTS", out)
    monkeypatch.setattr(results, "ROOT", tmp_path)
    assert results.main([]) == 2
    assert "results: held-out episode of vsenvs/PBVSArm-v1" in capsys.readouterr().err
    assert not list(out.glob("*.png")) and not (out / "summary.md").exists()
    episodes[3]["context"] = {"hand_eye_alpha": 0.1}  # a context without the feature's inputs
    (out / "compare.json").write_text(json.dumps(_compare(episodes)))
    with pytest.raises(
        ValueError, match=r"seed 2: hand-eye rotation angle needs .*'hand_eye_beta'"
    ):
        results.refresh(True, out, tmp_path)


def test_no_held_out_episodes_draw_no_plot_and_say_so(tmp_path, capsys):
    nominal = [e for e in _runs() if e["condition"] == "nominal"]
    out = _folder(tmp_path, _compare(nominal))
    results.refresh(False, out, tmp_path)
    assert "no 'held-out plants' episodes" in capsys.readouterr().err
    assert not list(out.glob("*.png")) and "![" not in (out / "summary.md").read_text()


def test_rebase_moves_relative_links_only():
    text = "![a](x.png) [b](https://e.org/y) [c](#h) [d](../d.md)"
    source = "docs/results/summary.md"
    assert results.rebase(text, source, ".") == (
        "![a](docs/results/x.png) [b](https://e.org/y) [c](#h) [d](docs/d.md)"
    )
    assert results.rebase(text, source, "docs") == (
        "![a](results/x.png) [b](https://e.org/y) [c](#h) [d](d.md)"
    )
    assert results.rebase(text, source, "docs/results") == text


def test_key_features_resolve_to_derived_features():
    from vsenvs.contexts import Derived

    for d in DECLARATIONS.values():
        if d.key_feature is not None:
            assert isinstance(resolve(d.key_feature), Derived), d.id
