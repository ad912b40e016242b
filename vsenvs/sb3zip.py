"""The one reader of SB3 zips: members, ``data`` JSON, algorithm and spaces, unpickling nothing.

An SB3 zip (``BaseAlgorithm.save``) holds ``data`` (JSON; an entry JSON cannot hold is
cloudpickled under ``:serialized:``, beside readable reprs of its attributes), ``policy.pth``
and other ``*.pth`` files (torch tensors), ``_stable_baselines3_version`` and
``system_info.txt``. :func:`read` parses it inertly (JSON and pickle opcodes, never a pickle
run) and :func:`validate` also loads every ``*.pth`` with ``torch.load(weights_only=True)``, as
SB3 does, so a file that would fail (or run code) when its job runs fails here, up front, with
one :class:`AgentFileError` naming the file and what is wrong.

A zip is a decompression bomb when a small file declares or inflates to gigabytes: every
member's declared size and its actual decompressed size (read in chunks, stopped past the cap)
are capped by :class:`Limits` (defaults :data:`LIMITS`, about 100 times the shipped agents'
largest files). Needs gymnasium and numpy only; :func:`validate` imports torch.
"""

from __future__ import annotations

import base64
import binascii
import io
import json
import lzma
import pickletools
import re
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeGuard

import gymnasium as gym
import numpy as np

__all__ = [
    "ALGORITHMS",
    "BUFFER_MODULES",
    "LIMITS",
    "POLICY_MODULES",
    "REQUIRED",
    "SERIALIZED",
    "TRAINING_STATE",
    "AgentFileError",
    "AgentZip",
    "Limits",
    "Space",
    "check_spaces",
    "file_bytes",
    "observation_kwargs",
    "read",
    "sb3_observation_space",
    "space_of",
    "validate",
    "zip_algorithm",
]

MiB = 1 << 20

#: SB3 algorithms a zip can name (the classes of stable_baselines3 and sb3_contrib).
ALGORITHMS = ("ppo", "a2c", "sac", "td3", "ddpg", "dqn", "tqc", "trpo", "ars", "qrdqn")
#: Serialized entries of ``data`` that only training uses, and the neutral values a zip loaded
#: for acting gets instead (as ``rl_zoo3.enjoy`` loads agents).
TRAINING_STATE: dict[str, Any] = {
    "learning_rate": 0.0,
    "lr_schedule": 0.0,
    "clip_range": 0.0,
    "clip_range_vf": None,
    "action_noise": None,
    "train_freq": 1,
    "target_entropy": "auto",
    "rollout_buffer_class": None,
    "_last_obs": None,
    "_last_original_obs": None,
    "_last_episode_starts": None,
    "ep_info_buffer": None,
    "ep_success_buffer": None,
}
#: Every ``:serialized:`` entry a zip may have: each is rebuilt without unpickling it (the
#: classes from fixed lists, the spaces from the environment, training state as above).
SERIALIZED = frozenset(TRAINING_STATE) | {
    "policy_class",
    "replay_buffer_class",
    "observation_space",
    "action_space",
}
#: Modules a zip's policy class may come from: vsenvs' scaled policies (named
#: ``benchmarks.train.*`` in zips saved before ``vsenvs.agents`` existed) and SB3's own.
POLICY_MODULES = ("vsenvs.agents", "benchmarks.train")
_SB3_POLICY_MODULE = re.compile(r"(?:stable_baselines3|sb3_contrib)\.\w+\.policies")
#: The modules of the replay buffers SB3 rebuilds: HER's, or the default one for the space.
BUFFER_MODULES = ("stable_baselines3.her.her_replay_buffer", "stable_baselines3.common.buffers")
#: Members without which SB3 cannot load a zip.
REQUIRED = ("data", "policy.pth")


@dataclass(frozen=True)
class Limits:
    """Caps on a zip, in bytes unless named otherwise (a file past one is refused).

    ``file``: the zip itself; ``member``: each member, declared and decompressed; ``data``:
    the ``data`` JSON; ``total``: all members together; ``members``: how many there are.
    """

    file: int = 512 * MiB
    member: int = 256 * MiB
    data: int = 16 * MiB
    total: int = 512 * MiB
    members: int = 64


#: The default caps: the shipped agents' largest member is 0.5 MB, their ``data`` 16 kB.
LIMITS = Limits()


class AgentFileError(ValueError):
    """An SB3 zip that is malformed, oversized, or would need unpickling: names the file."""


@dataclass(frozen=True)
class Space:
    """A space as an SB3 zip records it, or as an environment has it: the kind (``"Box"``,
    ``"Dict"``, ...), the shape and dtype, and a Dict's entries (sorted by key)."""

    kind: str
    shape: tuple[int, ...] | None = None
    dtype: str | None = None
    entries: tuple[tuple[str, Space], ...] = ()

    def __str__(self) -> str:
        if self.kind == "Dict":
            return "Dict(" + ", ".join(f"{k}: {s}" for k, s in self.entries) + ")"
        details = [str(self.shape) if self.shape is not None else "", self.dtype or ""]
        return f"{self.kind}({', '.join(d for d in details if d)})"


def space_of(space: gym.Space) -> Space:
    """The :class:`Space` of a live Gymnasium space (what :func:`check_spaces` compares)."""
    if isinstance(space, gym.spaces.Dict):
        return Space("Dict", entries=tuple(sorted((k, space_of(s)) for k, s in space.items())))
    shape = None if space.shape is None else tuple(int(n) for n in space.shape)
    dtype = None if space.dtype is None else np.dtype(space.dtype).name
    return Space(type(space).__name__, shape, dtype)


def _channels_last_image(space: gym.Space) -> TypeGuard[gym.spaces.Box]:
    """An image Box SB3 transposes: uint8 ``(H, W, C)`` in [0, 255] whose smallest axis is not
    the first (SB3's ``is_image_space`` and ``is_image_space_channels_first``)."""
    return (
        isinstance(space, gym.spaces.Box)
        and len(space.shape) == 3
        and space.dtype == np.uint8
        and bool(np.all(space.low == 0) and np.all(space.high == 255))
        and int(np.argmin(space.shape)) != 0
    )


def _channels_first(space: gym.spaces.Box) -> gym.spaces.Box:
    height, width, channels = space.shape
    return gym.spaces.Box(0, 255, (channels, height, width), space.dtype)


def sb3_observation_space(space: gym.Space) -> gym.Space:
    """The observation space an SB3 model has for an env of ``space``, the one its zip
    records: channels-last images (a Box, or a Dict's entries) made channels-first, as SB3's
    ``VecTransposeImage`` wraps them; any other space as it is."""
    if isinstance(space, gym.spaces.Dict):
        if not any(_channels_last_image(s) for s in space.values()):
            return space
        return gym.spaces.Dict(
            {k: _channels_first(s) if _channels_last_image(s) else s for k, s in space.items()}
        )
    return _channels_first(space) if _channels_last_image(space) else space


@dataclass(frozen=True)
class AgentZip:
    """A zip read by :func:`read`: its name (for messages), members, ``data``, algorithm and
    spaces."""

    name: str
    members: dict[str, bytes]
    data: dict[str, Any]
    algo: str
    observation_space: Space
    action_space: Space


def observation_kwargs(agent: AgentZip) -> dict[str, Any]:
    """The vsenvs kwargs of the observation an agent's zip records: ``obs_type="pixels"`` and
    its ``pixel_size`` for a channels-first uint8 image (as SB3 records a vsenvs image),
    ``"state_pixels"`` for a Dict with such a ``"pixels"`` entry, none for a state agent."""
    space = agent.observation_space
    entries = dict(space.entries)
    image, obs_type = (entries.get("pixels"), "state_pixels") if entries else (space, "pixels")
    if (
        image is None
        or image.kind != "Box"
        or image.dtype != "uint8"
        or image.shape is None
        or len(image.shape) != 3
        or image.shape[0] != 3
    ):
        return {}
    return {"obs_type": obs_type, "pixel_size": (image.shape[2], image.shape[1])}


def _fail(name: str, what: str) -> AgentFileError:
    return AgentFileError(f"{name}: {what}")


def file_bytes(path: Path, limits: Limits = LIMITS) -> bytes:
    """The content of ``path``, refused past ``limits.file`` before it is read."""
    try:
        size = path.stat().st_size
        if size > limits.file:
            raise _fail(str(path), f"is {size} bytes, over the {limits.file}-byte cap of a zip")
        return path.read_bytes()
    except OSError as error:
        raise _fail(str(path), f"is not an SB3 zip: cannot read it ({error})") from error


def _members(content: bytes, name: str, limits: Limits) -> dict[str, bytes]:
    """Every member of the zip ``content``, each capped when declared and when decompressed."""
    try:
        with zipfile.ZipFile(io.BytesIO(content)) as archive:
            infos = archive.infolist()
            names = [info.filename for info in infos]
            if len(infos) > limits.members:
                raise _fail(name, f"has {len(infos)} members, over the cap of {limits.members}")
            if len(set(names)) < len(names):
                raise _fail(name, "names a member twice")
            for info in infos:
                cap = limits.data if info.filename == "data" else limits.member
                if info.file_size > cap:
                    raise _fail(
                        name,
                        f"member {info.filename!r} declares {info.file_size} bytes, over its "
                        f"{cap}-byte cap",
                    )
            declared = sum(info.file_size for info in infos)
            if declared > limits.total:
                raise _fail(name, f"declares {declared} bytes, over the {limits.total}-byte cap")
            return {info.filename: _member(archive, info, name, limits) for info in infos}
    except AgentFileError:
        raise
    except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, OSError, zlib.error) as error:
        raise _fail(name, f"is not an SB3 zip: {error}") from error
    except (ValueError, NotImplementedError, RuntimeError, lzma.LZMAError) as error:
        # zipfile's own errors on a damaged header, compression method or encryption.
        raise _fail(name, f"is not a readable zip: {error}") from error


def _member(archive: zipfile.ZipFile, info: zipfile.ZipInfo, name: str, limits: Limits) -> bytes:
    """One member's bytes, read in chunks and stopped as soon as it passes its cap (zipfile
    itself also stops at the declared size, then fails the member's CRC)."""
    cap = limits.data if info.filename == "data" else limits.member
    chunks, size = [], 0
    with archive.open(info) as stream:
        while chunk := stream.read(1 * MiB):
            size += len(chunk)
            if size > cap:
                raise _fail(name, f"member {info.filename!r} decompresses past its {cap}-byte cap")
            chunks.append(chunk)
    return b"".join(chunks)


def _data(members: dict[str, bytes], name: str) -> dict[str, Any]:
    """The ``data`` JSON object of a zip's members."""
    if "data" not in members:
        raise _fail(name, "is not an SB3 zip: it has no 'data' member")
    try:
        data = json.loads(members["data"])
    except (ValueError, RecursionError) as error:  # JSONDecodeError, UnicodeDecodeError
        raise _fail(name, f"its 'data' is not JSON: {error}") from error
    if not isinstance(data, dict):
        raise _fail(name, f"its 'data' is a JSON {type(data).__name__}, not an object")
    return data


def _serialized(data: dict[str, Any]) -> dict[str, dict[str, Any]]:
    return {k: v for k, v in data.items() if isinstance(v, dict) and ":serialized:" in v}


def _global(entry: dict[str, Any], name: str, key: str) -> tuple[str, str]:
    """The module and name of the last global a ``:serialized:`` pickle refers to, read from
    its opcodes (nothing is unpickled)."""
    strings: list[str] = []
    module = qualname = ""
    try:
        blob = base64.b64decode(entry[":serialized:"], validate=True)
        for opcode, arg, _ in pickletools.genops(blob):
            if opcode.name == "GLOBAL":
                module, qualname = str(arg).split(" ")
            elif opcode.name == "STACK_GLOBAL":
                module, qualname = strings[-2:]
            elif isinstance(arg, str):
                strings.append(arg)
    except (TypeError, ValueError, binascii.Error) as error:
        raise _fail(name, f"its {key!r} is not a readable pickle: {error}") from error
    return module, qualname


def _algorithm(data: dict[str, Any], name: str) -> str:
    """The algorithm that saved the zip, told by its policy class (module docstring).

    ``stable_baselines3.<algo>.policies`` names it, or the class name does
    (``ScaledPPOPolicy``); SB3's shared actor-critic class is PPO's when the zip has PPO's
    clip range, else A2C's.
    """
    entry = data.get("policy_class")
    if not isinstance(entry, dict) or ":serialized:" not in entry:
        raise _fail(name, "is not an SB3 zip with a policy class")
    module, qualname = _global(entry, name, "policy_class")
    match = re.match(r"(?:stable_baselines3|sb3_contrib)\.(\w+)\.", module)
    if match and match.group(1) in ALGORITHMS:
        return match.group(1)
    named = [algo for algo in ALGORITHMS if algo.upper() in qualname]
    if named:
        return max(named, key=len)
    if "ActorCritic" in qualname:
        return "ppo" if "clip_range" in data else "a2c"
    raise _fail(
        name,
        f"cannot tell which SB3 algorithm ({', '.join(ALGORITHMS)}) saved it: its policy "
        f"class {module}.{qualname} names none",
    )


def _check_classes(data: dict[str, Any], name: str) -> None:
    """Every ``:serialized:`` entry is one :data:`SERIALIZED` names, and the classes come
    from modules whose classes are rebuilt without unpickling."""
    serialized = _serialized(data)
    unknown = sorted(set(serialized) - SERIALIZED)
    if unknown:
        raise _fail(
            name,
            f"its {', '.join(map(repr, unknown))} is a pickled object that cannot be rebuilt "
            "without unpickling it; load the file with SB3 only if you trust it",
        )
    module = serialized.get("policy_class", {}).get("__module__")
    if module is not None and not (
        module in POLICY_MODULES or _SB3_POLICY_MODULE.fullmatch(str(module))
    ):
        raise _fail(
            name,
            f"its policy class comes from module {module!r}, which is neither vsenvs' nor "
            "SB3's; loading it would run code from the file",
        )
    buffer = serialized.get("replay_buffer_class", {}).get("__module__", BUFFER_MODULES[1])
    if buffer not in BUFFER_MODULES:
        raise _fail(name, f"its replay buffer class comes from unknown module {buffer!r}")


def _shape(value: Any) -> tuple[int, ...] | None:
    if value is None:
        return None
    if not isinstance(value, list) or not all(
        isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in value
    ):
        raise ValueError(f"shape {value!r} is not a list of sizes")
    return tuple(value)


#: A Dict entry in the repr SB3 records: ``'key': Kind(`` (the arguments follow).
_ENTRY = re.compile(r"'([^'\\]+)': (\w+)\(")
#: The end of a Box's repr: ``..., (18,), float32)``.
_BOX_END = re.compile(r"\(((?:\d+, ?)*\d*),?\), (\w+)\)$")


def _dict_entries(text: Any) -> tuple[tuple[str, Space], ...]:
    """The entries of a Dict space from the repr of its ``spaces`` that SB3 records."""
    if not isinstance(text, str) or not (text.startswith("{") and text.endswith("}")):
        raise ValueError(f"Dict entries {str(text)[:80]!r} are not a repr of a dict")
    starts = list(_ENTRY.finditer(text))
    if not starts and text != "{}":
        raise ValueError(f"Dict entries {text[:80]!r} name no space")
    entries = []
    for here, following in zip(starts, [*starts[1:], None], strict=True):
        end = following.start() if following else len(text) - 1
        arguments = text[here.end() : end].rstrip(", ")
        kind, shape, dtype = here.group(2), None, None
        if kind == "Box":
            box = _BOX_END.search(arguments)
            if box is None:
                raise ValueError(f"Dict entry {here.group(1)!r} is not a readable Box")
            shape = tuple(int(n) for n in re.findall(r"\d+", box.group(1)))
            dtype = box.group(2)
        entries.append((here.group(1), Space(kind, shape, dtype)))
    return tuple(sorted(entries))


def _space(data: dict[str, Any], name: str, key: str) -> Space:
    """The observation or action space the zip records, from the readable fields SB3 writes
    beside the pickle (``:type:``, ``_shape``, ``dtype``, a Dict's ``spaces`` repr)."""
    entry = data.get(key)
    if not isinstance(entry, dict):
        raise _fail(name, f"is not an SB3 zip: it records no {key}")
    kind = re.fullmatch(r"<class '(?:[\w.]+\.)?(\w+)'>", str(entry.get(":type:")))
    try:
        if kind is None:
            raise ValueError(f"type {str(entry.get(':type:'))[:80]!r} is not a class")
        if kind.group(1) == "Dict":
            return Space("Dict", entries=_dict_entries(entry.get("spaces")))
        dtype = entry.get("dtype")
        if dtype is not None and not isinstance(dtype, str):
            raise ValueError(f"dtype {dtype!r} is not a name")
        return Space(kind.group(1), _shape(entry.get("_shape")), dtype)
    except ValueError as error:
        raise _fail(name, f"its {key} cannot be read: {error}") from error


def _source(source: bytes | Path | str, name: str | None, limits: Limits) -> tuple[bytes, str]:
    if isinstance(source, bytes):
        if len(source) > limits.file:
            raise _fail(name or "zip", f"is {len(source)} bytes, over the {limits.file}-byte cap")
        return source, name or "zip"
    return file_bytes(Path(source), limits), name or str(source)


def read(
    source: bytes | Path | str, *, name: str | None = None, limits: Limits = LIMITS
) -> AgentZip:
    """The SB3 zip ``source`` (its bytes, or a path) read inertly: members (capped),
    ``data``, algorithm and spaces, its serialized entries all ones that are rebuilt without
    unpickling. ``name`` names it in errors (default: the path). Raises :class:`AgentFileError`.
    """
    content, name = _source(source, name, limits)
    members = _members(content, name, limits)
    missing = [member for member in REQUIRED if member not in members]
    if missing:
        raise _fail(name, f"is not an SB3 zip: it has no {', '.join(map(repr, missing))}")
    data = _data(members, name)
    _check_classes(data, name)
    return AgentZip(
        name,
        members,
        data,
        _algorithm(data, name),
        _space(data, name, "observation_space"),
        _space(data, name, "action_space"),
    )


def _tensors(agent: AgentZip) -> None:
    """Every ``*.pth`` member loads as SB3 loads it (``torch.load(weights_only=True)``: no
    pickled code), and ``policy.pth`` is a state dict (names to tensors)."""
    import torch

    for member, blob in agent.members.items():
        if not member.endswith(".pth"):
            continue
        try:
            value = torch.load(io.BytesIO(blob), map_location="cpu", weights_only=True)
        except Exception as error:  # torch raises whatever its parser hits on bad bytes
            raise _fail(
                agent.name, f"its {member!r} does not load as tensors only: {error}"
            ) from error
        if member == "policy.pth" and not (
            isinstance(value, dict)
            and all(isinstance(k, str) and isinstance(t, torch.Tensor) for k, t in value.items())
        ):
            raise _fail(agent.name, "its 'policy.pth' is not a state dict of tensors")


def validate(
    source: bytes | Path | str, *, name: str | None = None, limits: Limits = LIMITS
) -> AgentZip:
    """:func:`read`, and every tensor file loaded as SB3 will load it: after this, only a
    mismatch with the environment (:func:`check_spaces`) can stop the zip from loading."""
    agent = read(source, name=name, limits=limits)
    _tensors(agent)
    return agent


def check_spaces(agent: AgentZip, where: str, env: gym.Env) -> None:
    """Refuse ``agent`` on ``env`` (``where`` names it, e.g. its ID) unless the spaces the zip
    records have the kinds, shapes and dtypes SB3 gives the env's (its weights fit no other;
    images channels-first, :func:`sb3_observation_space`)."""
    spaces = {
        "observation_space": sb3_observation_space(env.observation_space),
        "action_space": env.action_space,
    }
    for key, space in spaces.items():
        mine, theirs = getattr(agent, key), space_of(space)
        if mine != theirs:
            raise _fail(
                agent.name,
                f"its {key.replace('_', ' ')} {mine} is not the one of {where}, {theirs}; the "
                "agent was trained on another task",
            )


def zip_algorithm(path: Path | str, *, limits: Limits = LIMITS) -> str:
    """The SB3 algorithm that saved the zip at ``path`` (``"ppo"``, ``"sac"``, ...), read from
    its ``data`` alone (capped, nothing unpickled)."""
    content, name = _source(path, None, limits)
    return _algorithm(_data(_members(content, name, limits), name), name)
