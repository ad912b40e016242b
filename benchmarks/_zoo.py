"""``python -m benchmarks._zoo ARGS``: ``python -m rl_zoo3.train ARGS`` (what ``python -m
benchmarks train`` runs), training on an ID's native vector environment where it has one.

When the hyperparameters ask for ``n_envs > 1`` and the ID's spec has a ``vector_entry_point``,
the environments are ``gym.make_vec(id, num_envs=n_envs, vectorization_mode=
"vector_entry_point", **env_kwargs)`` in :class:`vsenvs.sb3_vec.SB3VecEnv`, with a
``VecMonitor`` for the episode statistics (``info_keywords`` as the yml's ``monitor_kwargs``);
the yml's per-environment ``env_wrapper`` (``FailurePenalty``, ``SuccessBonus``) is applied to
each sub-environment's steps by the adapter, and rl_zoo3's own VecEnv wrappers
(``vec_env_wrapper``, ``VecNormalize``, frame stacking) follow as usual. Otherwise rl_zoo3's
path: one ``gym.make`` per sub-environment, each in a ``Monitor`` and the ``env_wrapper``, in
a ``DummyVecEnv`` (docs/vector.md).
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import rl_zoo3.train
from gymnasium.vector import AutoresetMode
from rl_zoo3.exp_manager import ExperimentManager
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecMonitor

from vsenvs.sb3_vec import SB3VecEnv


class VectorExperimentManager(ExperimentManager):
    """rl_zoo3's experiment manager, its environments natively vectorised where an ID can."""

    def create_envs(self, n_envs: int, eval_env: bool = False, no_log: bool = False) -> VecEnv:
        spec = gym.spec(self.env_name.gym_id)
        native = spec.vector_entry_point is not None and n_envs > 1
        trains_natively = spec.vector_entry_point is not None and self.n_envs > 1
        if not (native or (eval_env and trains_natively)):
            return super().create_envs(n_envs, eval_env, no_log)
        if self.vec_env_class is not DummyVecEnv or self.vec_env_kwargs:
            raise ValueError(
                f"--vec-env: {spec.id} trains on its vector_entry_point: leave rl_zoo3's "
                "VecEnv class and its kwargs at their defaults"
            )
        unknown = set(self.monitor_kwargs) - {"info_keywords"}
        if unknown:
            raise ValueError(f"monitor_kwargs: VecMonitor takes info_keywords only, got {unknown}")
        keywords = tuple(self.monitor_kwargs.get("info_keywords", ()))
        if native:
            kwargs = self.eval_env_kwargs if eval_env else self.env_kwargs
            log_dir = None if eval_env or no_log else self.save_path
            self.vec_env_class = _native(
                spec.id, n_envs, kwargs, log_dir, keywords, self.env_wrapper
            )
        else:  # an evaluation env wrapped as the training one, for SB3's VecNormalize sync
            self.vec_env_class = _monitored(keywords)
        try:  # rl_zoo3's tail (vec_env_wrapper, VecNormalize, ...) wraps the env built here
            return super().create_envs(n_envs, eval_env, no_log)
        finally:
            self.vec_env_class = DummyVecEnv


def _native(
    env_id: str,
    n_envs: int,
    kwargs: dict[str, Any],
    log_dir: str | None,
    info_keywords: tuple[str, ...],
    env_wrapper: Callable[[gym.Env], gym.Env] | None,
) -> Any:
    """A stand-in for rl_zoo3's VecEnv class: ignores the per-environment factories it is
    given and builds ``env_id``'s native vector environment in the adapter (with the yml's
    ``env_wrapper`` on each sub-environment) and a VecMonitor."""

    def build(env_fns: list[Any], **_: Any) -> VecEnv:
        if log_dir is not None:
            os.makedirs(log_dir, exist_ok=True)  # VecMonitor writes log_dir/monitor.csv
        env = gym.make_vec(  # SB3 resets in the step that ends an episode: SAME_STEP
            env_id,
            num_envs=n_envs,
            vectorization_mode="vector_entry_point",
            **{"autoreset_mode": AutoresetMode.SAME_STEP, **kwargs},
        )
        adapter = SB3VecEnv(env, env_wrapper)
        return VecMonitor(adapter, filename=log_dir, info_keywords=info_keywords)

    return build


def _monitored(info_keywords: tuple[str, ...]) -> Any:
    """A stand-in for rl_zoo3's VecEnv class: its DummyVecEnv in a VecMonitor.

    SB3's EvalCallback copies the training env's VecNormalize statistics into the evaluation
    env's by walking both wrapper chains in step, so an evaluation env on rl_zoo3's path (its
    sub-environments in Monitors already: the VecMonitor counts the same episodes) gets the
    VecMonitor layer the natively vectorised training env has.
    """

    def build(env_fns: list[Any], **_: Any) -> VecEnv:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", "The environment is already wrapped with a `Monitor`")
            return VecMonitor(DummyVecEnv(env_fns), info_keywords=info_keywords)

    return build


def run() -> None:
    """rl_zoo3's ``train()`` (its command line from ``sys.argv``) with
    :class:`VectorExperimentManager`."""
    rl_zoo3.train.ExperimentManager = VectorExperimentManager  # type: ignore[misc]
    rl_zoo3.train.train()


if __name__ == "__main__":
    run()
