"""Trained agents of the vsenvs tasks: their policy classes, training wrappers and safe loading.

Needs torch, stable-baselines3 and sb3-contrib (``pip install "vsenvs[rl]"``); ``import vsenvs``
does not import this module.

- :class:`ScaledPPOPolicy`, :class:`ScaledSACPolicy`, :class:`ScaledTQCPolicy`: SB3's MLP
  policies on :class:`ScaledObservation` features, so that a saved zip is the whole policy.
- :class:`FailurePenalty`, :class:`SuccessBonus`: training-only reward terms.
- A folder of agents in rl-baselines3-zoo's layout (:func:`model_path`), with a manifest
  (:data:`MANIFEST`: the SHA-256 of every file) that is checked before a file is read; the
  shipped agents' folder is :data:`MODELS` (``python -m benchmarks models --path``). Agents
  trained on a distribution of plants (``context="train"``, docs/contexts.md) live in its
  subfolder ``context-train/``, a folder of the same layout under the same manifest
  (:func:`context_dir`).
- :func:`load_zip`: an SB3 zip loaded without unpickling anything from it. SB3 unpickles every
  ``:serialized:`` entry of the zip's ``data`` with cloudpickle unless ``custom_objects``
  replaces it; the zip is first validated by :mod:`vsenvs.sb3zip` (caps, members, entries,
  tensors, spaces against the environment), then :func:`safe_custom_objects` replaces every
  serialized entry by a value built here (the policy class from a fixed list, the spaces from
  the environment, neutral values for training-only state), and the weights load with
  ``torch.load(weights_only=True)``, SB3's default. A zip loaded so is for acting: its
  learning rate is 0 and its training state empty (as ``rl_zoo3.enjoy`` loads agents).

Agents of a goal variant (``...Goal-v1``, trained with HER) load only with ``env=``, as SB3
requires for a ``HerReplayBuffer``: every loader here takes the environment.
"""

from __future__ import annotations

import hashlib
import io
import json
import re
from pathlib import Path
from typing import Any

import gymnasium as gym

try:
    import torch as th
    from sb3_contrib.tqc.policies import TQCPolicy
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.common.preprocessing import get_flattened_obs_dim, is_image_space
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
    from stable_baselines3.her.her_replay_buffer import HerReplayBuffer
    from stable_baselines3.sac.policies import SACPolicy
except ModuleNotFoundError as error:
    if error.name not in ("torch", "stable_baselines3", "sb3_contrib"):
        raise
    raise ModuleNotFoundError(
        f'vsenvs.agents needs {error.name}, which is not installed: pip install "vsenvs[rl]"',
        name=error.name,
    ) from error

from controllers import validate
from vsenvs import sb3zip
from vsenvs.contexts import DISTRIBUTIONS

__all__ = [
    "MANIFEST",
    "MODELS",
    "FailurePenalty",
    "ManifestError",
    "ScaledObservation",
    "ScaledPPOPolicy",
    "ScaledSACPolicy",
    "ScaledTQCPolicy",
    "SuccessBonus",
    "algorithm_class",
    "context_dir",
    "load_shipped",
    "load_zip",
    "model_path",
    "read_manifest",
    "run_dir",
    "safe_custom_objects",
    "shipped_zips",
    "verified_bytes",
    "write_manifest",
    "zoo_name",
]

#: The manifest of a models folder: ``{"sha256": {relative path: hex digest}}``.
MANIFEST = "manifest.json"
#: The shipped agents' folder: ``benchmarks/models``, which the vsenvs distribution installs
#: beside this package (as package data of ``benchmarks``), found from here so that it is
#: found from any working directory.
MODELS = Path(__file__).resolve().parent.parent / "benchmarks" / "models"


class FailurePenalty(gym.Wrapper):
    """Training only: subtract ``penalty`` from the reward of a step that ends in failure.

    Every vsenvs reward is a negative error, so an episode that ends early by failure
    (leaving the valid region, losing the target, a joint limit) stops the costs and would
    beat servoing; the penalty (same units as the reward) removes that incentive. A time-limit
    truncation and a success are not failures.
    """

    def __init__(self, env: gym.Env, penalty: float = 10.0) -> None:
        super().__init__(env)
        self.penalty = validate.real("penalty", penalty, low=0.0)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        observation, reward, terminated, truncated, info = self.env.step(action)
        if terminated and not info["is_success"]:
            reward = float(reward) - self.penalty
        return observation, float(reward), terminated, truncated, info


class SuccessBonus(gym.Wrapper):
    """Training only: add ``bonus`` to the reward of a step that ends within tolerance.

    Near the goal a negative-error reward barely separates "just outside the tolerance" from
    "inside" (on the 3-D IBVS task, 2.2 mm against 1.9 mm per step, against centimetres at the
    start), so an agent may settle just outside it; the bonus (same units as the reward) makes
    the tolerance itself worth reaching. In the tracking variants, which do not end on success,
    it pays every step on target.
    """

    def __init__(self, env: gym.Env, bonus: float = 1.0) -> None:
        super().__init__(env)
        self.bonus = validate.real("bonus", bonus, low=0.0)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        observation, reward, terminated, truncated, info = self.env.step(action)
        if info["is_success"]:
            reward = float(reward) + self.bonus
        return observation, float(reward), terminated, truncated, info


class ScaledObservation(BaseFeaturesExtractor):
    """Features: the observation flattened (a Dict's entries concatenated) times ``scale``.

    vsenvs observations are errors and features in m and rad, a few cm or mm near the goal;
    scaling them to O(1) inside the policy (rather than by a ``VecNormalize`` wrapper, whose
    statistics live outside the zip) keeps the saved zip the whole policy.
    """

    def __init__(self, observation_space: gym.Space, scale: float = 10.0) -> None:
        super().__init__(observation_space, get_flattened_obs_dim(observation_space))
        self.scale = float(scale)
        # A Dict's keys, in the order its flattened dimension counts them.
        spaces = observation_space.spaces if isinstance(observation_space, gym.spaces.Dict) else {}
        self._keys = tuple(spaces)

    def forward(self, observations: th.Tensor | dict[str, th.Tensor]) -> th.Tensor:
        if isinstance(observations, dict):
            parts = [th.flatten(observations[key], 1) for key in self._keys]
            return self.scale * th.cat(parts, dim=1)
        return self.scale * th.flatten(observations, 1)


class _Scaled:
    """Policy mixin: :class:`ScaledObservation` features (``observation_scale`` kwarg)."""

    def __init__(self, *args: Any, observation_scale: float = 10.0, **kwargs: Any) -> None:
        kwargs["features_extractor_class"] = ScaledObservation
        kwargs["features_extractor_kwargs"] = {"scale": observation_scale}
        super().__init__(*args, **kwargs)


class ScaledPPOPolicy(_Scaled, ActorCriticPolicy):
    """PPO's actor-critic MLP on :class:`ScaledObservation` features (Box or Dict spaces)."""


class ScaledSACPolicy(_Scaled, SACPolicy):
    """SAC's MLPs on :class:`ScaledObservation` features (Box or Dict spaces)."""


class ScaledTQCPolicy(_Scaled, TQCPolicy):
    """TQC's MLPs on :class:`ScaledObservation` features (Box or Dict spaces)."""


#: The scaled policy of each algorithm; zips saved before this module existed name them
#: ``benchmarks.train.Scaled*Policy`` (:data:`vsenvs.sb3zip.POLICY_MODULES`).
_SCALED = {"ppo": ScaledPPOPolicy, "sac": ScaledSACPolicy, "tqc": ScaledTQCPolicy}


class ManifestError(ValueError):
    """A models file that the manifest does not list, whose digest differs from it, or a
    manifest that is not one (each names the file)."""


def zoo_name(env_id: str) -> str:
    """``env_id`` as rl-baselines3-zoo names its folders and zips (``huggingface_sb3``'s
    ``EnvironmentName``: ``"vsenvs/CableRobot-v1"`` → ``"vsenvs-CableRobot-v1"``)."""
    return env_id.replace("/", "-")


def context_dir(models: Path, context: str | None = None) -> Path:
    """The folder, inside the models folder ``models``, of the agents trained on the plants of
    the distribution ``context`` (one of :data:`vsenvs.contexts.DISTRIBUTIONS`):
    ``<models>/context-<context>``, in rl-baselines3-zoo's layout of its own (so
    ``rl_zoo3.enjoy -f`` runs its agents) and listed in the manifest of ``models``; ``None``
    (trained on the plant the kwargs give): ``models`` itself."""
    if context is None:
        return Path(models)
    if context not in DISTRIBUTIONS:
        raise ValueError(f"context must be None or one of {DISTRIBUTIONS}, got {context!r}")
    return Path(models) / f"context-{context}"


def run_dir(models: Path, env_id: str, algo: str, context: str | None = None) -> Path:
    """The run folder of ``algo`` on ``env_id``: ``<context dir>/<algo>/<zoo name>_1``, the
    first experiment in rl-baselines3-zoo's layout (``rl_zoo3.utils.get_model_path``), in the
    folder of the agents trained on ``context`` (:func:`context_dir`)."""
    return context_dir(models, context) / algo / f"{zoo_name(env_id)}_1"


def model_path(models: Path, env_id: str, algo: str, context: str | None = None) -> Path:
    """The zip of ``algo`` on ``env_id``: ``<run dir>/<zoo name>.zip``, where ``rl_zoo3.enjoy``
    finds it; ``<run dir>/<zoo name>/`` holds its ``config.yml`` and ``args.yml``."""
    return run_dir(models, env_id, algo, context) / f"{zoo_name(env_id)}.zip"


def _digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def write_manifest(models: Path) -> Path:
    """(Re)write ``<models>/manifest.json``: the SHA-256 of every file under ``models``."""
    models = Path(models)
    files = sorted(p for p in models.rglob("*") if p.is_file() and p.name != MANIFEST)
    digests = {p.relative_to(models).as_posix(): _digest(p.read_bytes()) for p in files}
    path = models / MANIFEST
    path.write_text(json.dumps({"sha256": digests}, indent=1) + "\n")
    return path


#: The manifest's size cap (the shipped one is 7 kB), so a huge file is refused unread.
MANIFEST_BYTES = 16 * 2**20
_HEX_DIGEST = re.compile(r"[0-9a-f]{64}")


def read_manifest(models: Path) -> dict[str, str]:
    """The manifest of ``models``: relative path → SHA-256 hex digest.

    Raises :class:`ManifestError` naming the manifest when it is missing, oversized, not
    JSON, or not ``{"sha256": {path: 64 hex digits}}``.
    """
    path = Path(models) / MANIFEST
    if not path.is_file():
        raise ManifestError(f"{path} not found: no agent of {models} can be verified")
    try:
        if path.stat().st_size > MANIFEST_BYTES:
            raise ManifestError(f"{path} is over the manifest's {MANIFEST_BYTES}-byte cap")
        manifest = json.loads(path.read_bytes())
    except (OSError, ValueError, RecursionError) as error:  # ValueError: JSON, UTF-8
        raise ManifestError(f"{path} is not a readable JSON manifest: {error}") from error
    digests = manifest.get("sha256") if isinstance(manifest, dict) else None
    if not isinstance(digests, dict):
        raise ManifestError(f'{path} is not a manifest: expected {{"sha256": {{path: digest}}}}')
    bad = [k for k, v in digests.items() if not (isinstance(v, str) and _HEX_DIGEST.fullmatch(v))]
    if bad:
        raise ManifestError(f"{path}: the digest of {bad[0]!r} is not 64 lowercase hex digits")
    return dict(digests)


def verified_bytes(models: Path, path: Path) -> bytes:
    """The content of ``path`` (a file under ``models``), once its SHA-256 matches the manifest.

    Raises :class:`ManifestError` naming the file when the manifest does not list it or its
    digest differs. Callers use the returned bytes, not the file, so what was checked is what
    is loaded.
    """
    models, path = Path(models), Path(path)
    key = path.resolve().relative_to(models.resolve()).as_posix()
    expected = read_manifest(models).get(key)
    if expected is None:
        raise ManifestError(f"{path} is not listed in {models / MANIFEST}: refusing to load it")
    data = path.read_bytes()
    if _digest(data) != expected:
        raise ManifestError(
            f"{path} does not match {models / MANIFEST} (SHA-256 {_digest(data)}, listed "
            f"{expected}): the file was modified; refusing to load it"
        )
    return data


def shipped_zips(models: Path, env_id: str, context: str | None = None) -> dict[str, Path]:
    """The agents of ``env_id`` trained on ``context`` (:func:`context_dir`) that the manifest
    of ``models`` lists (algorithm: zip path)."""
    name = f"{zoo_name(env_id)}.zip"
    prefix = context_dir(Path(), context).parts
    out = {}
    for key in sorted(read_manifest(models)):
        parts = tuple(key.split("/"))
        head, tail = parts[: len(prefix)], parts[len(prefix) :]
        if head == prefix and len(tail) == 3 and tail[1:] == (f"{zoo_name(env_id)}_1", name):
            out[tail[0]] = Path(models) / key
    return out


def algorithm_class(algo: str) -> type[BaseAlgorithm]:
    """The SB3 or sb3-contrib algorithm named ``algo`` (one of :data:`vsenvs.sb3zip.ALGORITHMS`)."""
    import sb3_contrib
    import stable_baselines3

    if algo not in sb3zip.ALGORITHMS:
        raise ValueError(f"algo must name an SB3 or sb3-contrib algorithm, got {algo!r}")
    return getattr(stable_baselines3, algo.upper(), None) or getattr(sb3_contrib, algo.upper())


def _policy_class(entry: dict[str, Any], algo: str, env: gym.Env) -> type:
    """The policy class a zip names, chosen from the classes vsenvs and SB3 ship by the module
    the zip's JSON gives (never by unpickling it)."""
    module = entry.get("__module__")
    if module in sb3zip.POLICY_MODULES and algo in _SCALED:
        return _SCALED[algo]
    space = env.observation_space
    alias = (
        "MultiInputPolicy"
        if isinstance(space, gym.spaces.Dict)
        else "CnnPolicy"
        if is_image_space(space)
        else "MlpPolicy"
    )
    cls = algorithm_class(algo).policy_aliases.get(alias)
    if cls is None or cls.__module__ != module:
        raise ValueError(
            f"the zip's policy class comes from module {module!r}, which is neither vsenvs' "
            f"nor {algo.upper()}'s {alias}; loading it would run code from the file"
        )
    return cls


def safe_custom_objects(data: dict[str, Any], algo: str, env: gym.Env) -> dict[str, Any]:
    """SB3 ``custom_objects`` replacing every ``:serialized:`` entry of a zip's ``data``.

    ``data`` is the zip's ``data`` JSON, read as JSON (by :func:`vsenvs.sb3zip.read`, which
    refuses every entry not in :data:`vsenvs.sb3zip.SERIALIZED`). The policy and replay
    buffer classes come from fixed lists, the spaces from ``env`` (images channels-first, as
    SB3 wraps the env), training-only state gets neutral values; a class that cannot be
    rebuilt so is a ``ValueError`` naming it.
    """
    objects: dict[str, Any] = {}
    for key, entry in data.items():
        if not (isinstance(entry, dict) and ":serialized:" in entry):
            continue
        if key == "policy_class":
            objects[key] = _policy_class(entry, algo, env)
        elif key == "replay_buffer_class":
            her = entry.get("__module__") == HerReplayBuffer.__module__
            objects[key] = HerReplayBuffer if her else None  # None: SB3's default buffer
        elif key == "observation_space":  # as SB3 wraps the env: images channels-first
            objects[key] = sb3zip.sb3_observation_space(env.observation_space)
        elif key == "action_space":
            objects[key] = env.action_space
        elif key in sb3zip.TRAINING_STATE:
            objects[key] = sb3zip.TRAINING_STATE[key]
        else:
            raise ValueError(
                f"the zip's {key!r} is a pickled object that cannot be rebuilt without "
                "unpickling it; load the file with SB3 only if you trust it"
            )
    return objects


def load_zip(content: bytes, algo: str, env: gym.Env, *, name: str = "zip") -> Any:
    """The SB3 model in the zip ``content`` (bytes; ``name`` names it in errors), loaded on
    the CPU for acting in ``env`` without unpickling anything from it (module docstring).

    Raises :class:`vsenvs.sb3zip.AgentFileError` for a malformed or hostile zip, one saved by
    another algorithm than ``algo``, one whose spaces are not ``env``'s, or one SB3 fails on.
    """
    agent = sb3zip.validate(content, name=name)
    if agent.algo != algo:
        raise sb3zip.AgentFileError(f"{name}: it was saved by {agent.algo.upper()}, not {algo!r}")
    sb3zip.check_spaces(agent, str(getattr(env.unwrapped.spec, "id", None) or env), env)
    # verbose=0: SB3 would print "Wrapping the env in a DummyVecEnv." on stdout.
    objects = safe_custom_objects(agent.data, algo, env) | {"verbose": 0}
    try:
        return algorithm_class(algo).load(
            io.BytesIO(content), env=env, device="cpu", custom_objects=objects
        )
    except (AttributeError, IndexError, KeyError, RuntimeError, TypeError, ValueError) as error:
        # What validation cannot see without the algorithm: e.g. a missing optimizer state,
        # weights of other sizes than the zip's own settings give.
        raise sb3zip.AgentFileError(f"{name}: SB3 cannot load it: {error}") from error


def load_shipped(
    env_id: str,
    algo: str,
    env: gym.Env,
    models: Path | str | None = None,
    *,
    context: str | None = None,
) -> Any:
    """The ``algo`` agent of ``env_id`` trained on ``context`` (``None``: on one plant;
    ``"train"``: on the ``"train"`` distribution, :func:`context_dir`) in the folder ``models``
    (default :data:`MODELS`, the packaged agents), checked against its manifest, then loaded by
    :func:`load_zip` for acting in ``env``.

    The older argument order ``load_shipped(models, env_id, algo, env)`` is still accepted.
    """
    if isinstance(env, str) and isinstance(models, gym.Env):
        env_id, algo, env, models = algo, env, models, env_id
    models = MODELS if models is None else Path(models)
    path = model_path(models, env_id, algo, context)
    return load_zip(verified_bytes(models, path), algo, env, name=str(path))
