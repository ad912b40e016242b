"""The SB3 zip reader (vsenvs/sb3zip.py) and the manifest: hostile or malformed files end in
one error naming the file, never another exception, and nothing in them is unpickled."""

from __future__ import annotations

import base64
import io
import json
import os
import struct
import tempfile
import zipfile
from pathlib import Path

import cloudpickle
import gymnasium as gym
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import vsenvs
from benchmarks.agents import MODELS, SHIPPED_CONTEXTS
from vsenvs import agents, sb3zip

CABLE = "vsenvs/CableRobot-v1"
GOAL = "vsenvs/IBVS3DGoal-v1"
NAME = "user-agent.zip"
SHIPPED = sorted(
    (env_id, algo, path)
    for env_id in vsenvs.ENV_IDS
    for context in SHIPPED_CONTEXTS  # trained on one plant, and on the "train" set
    for algo, path in agents.shipped_zips(MODELS, env_id, context).items()
)


class _Payload:
    """Unpickling it creates the directory ``marker``: the code a hostile file would run."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return os.makedirs, (str(self.marker),)


def _cable_zip() -> bytes:
    return agents.model_path(MODELS, CABLE, "ppo").read_bytes()


def _members(content: bytes) -> dict[str, bytes]:
    with zipfile.ZipFile(io.BytesIO(content)) as archive:
        return {name: archive.read(name) for name in archive.namelist()}


def _zip(members: dict[str, bytes], method: int = zipfile.ZIP_STORED) -> bytes:
    target = io.BytesIO()
    with zipfile.ZipFile(target, "w", compression=method) as archive:
        for name, blob in members.items():
            archive.writestr(name, blob)
    return target.getvalue()


def _with_data(content: bytes, data: object) -> bytes:
    return _zip(_members(content) | {"data": json.dumps(data).encode()})


def _cable_data() -> dict:
    return json.loads(_members(_cable_zip())["data"])


def _pickled(obj: object) -> dict:
    return {":type:": "x", ":serialized:": base64.b64encode(cloudpickle.dumps(obj)).decode()}


def _declare_size(content: bytes, member: str, size: int) -> bytes:
    """``content`` with the uncompressed size of ``member`` set to ``size`` in its central
    directory record (the size zipfile trusts)."""
    blob = bytearray(content)
    with zipfile.ZipFile(io.BytesIO(content)) as archive:
        info = archive.getinfo(member)
    record = blob.index(b"PK\x01\x02")
    while blob[record + 46 : record + 46 + len(member)] != member.encode():
        record = blob.index(b"PK\x01\x02", record + 4)
    assert info.header_offset == struct.unpack_from("<I", blob, record + 42)[0]
    struct.pack_into("<I", blob, record + 24, size)
    return bytes(blob)


@pytest.mark.parametrize(("env_id", "algo", "path"), SHIPPED)
def test_every_shipped_zip_validates_with_its_algorithm_and_its_tasks_spaces(env_id, algo, path):
    agent = sb3zip.validate(path)
    assert agent.algo == algo == sb3zip.zip_algorithm(path)
    env = gym.make(env_id)
    assert agent.observation_space == sb3zip.space_of(env.observation_space)
    assert agent.action_space == sb3zip.space_of(env.action_space)
    sb3zip.check_spaces(agent, env_id, env)  # raises on a mismatch


def test_a_goal_agents_dict_space_is_read_entry_by_entry_from_its_repr():
    agent = sb3zip.read(agents.model_path(MODELS, GOAL, "sac"))
    entries = dict(agent.observation_space.entries)
    assert set(entries) == {"achieved_goal", "desired_goal", "observation"}
    assert entries["observation"] == sb3zip.Space("Box", (20,), "float32")
    assert str(agent.action_space) == "Box((6,), float32)"


def test_a_space_mismatch_names_both_spaces():
    agent = sb3zip.read(_cable_zip(), name=NAME)
    env = gym.make("vsenvs/PBVSArm-v1")
    message = rf"{NAME}: its observation space Box\(\(3,\), float32\) is not the one of .*PBVSArm"
    with pytest.raises(sb3zip.AgentFileError, match=message):
        sb3zip.check_spaces(agent, "vsenvs/PBVSArm-v1", env)


def test_a_decompression_bomb_is_refused_by_its_declared_and_its_actual_size():
    limits = sb3zip.Limits(member=256 * 1024, data=64 * 1024)
    members = _members(_cable_zip())
    bomb = _zip(members | {"policy.pth": bytes(1 << 20)}, zipfile.ZIP_DEFLATED)
    assert len(bomb) < 200_000  # 1 MiB of zeros deflates to about 1 kB
    with pytest.raises(
        sb3zip.AgentFileError, match="'policy.pth' declares 1048576 bytes, over its 262144-byte cap"
    ):
        sb3zip.read(bomb, name=NAME, limits=limits)
    # A header that lies (declares 1 kB of the 1 MiB) stops at the cap or at the lie.
    liar = _declare_size(bomb, "policy.pth", 1000)
    with pytest.raises(sb3zip.AgentFileError, match=NAME):
        sb3zip.read(liar, name=NAME, limits=limits)
    # The default caps: a member declaring 2 GB (the 2.2 MB zip) is refused unread.
    huge = _declare_size(_zip(members), "data", 2_000_000_000)
    with pytest.raises(sb3zip.AgentFileError, match="'data' declares 2000000000 bytes"):
        sb3zip.read(huge, name=NAME)
    with pytest.raises(sb3zip.AgentFileError, match="over the 1000-byte cap of a zip"):
        sb3zip.validate(agents.model_path(MODELS, CABLE, "ppo"), limits=sb3zip.Limits(file=1000))


def test_a_pickle_inside_policy_pth_is_refused_and_never_runs(tmp_path):
    marker = tmp_path / "payload-ran"
    pth = io.BytesIO()
    torch.save({"weight": _Payload(marker)}, pth)
    hostile = _zip(_members(_cable_zip()) | {"policy.pth": pth.getvalue()})
    sb3zip.read(hostile, name=NAME)  # the reader alone opens no tensor file
    with pytest.raises(sb3zip.AgentFileError, match=f"{NAME}: its 'policy.pth' does not load"):
        sb3zip.validate(hostile, name=NAME)
    assert not marker.exists()
    plain = _zip(_members(_cable_zip()) | {"policy.pth": torch_bytes([1.0])})
    with pytest.raises(sb3zip.AgentFileError, match="'policy.pth' is not a state dict"):
        sb3zip.validate(plain, name=NAME)


def torch_bytes(value: object) -> bytes:
    blob = io.BytesIO()
    torch.save(value, blob)
    return blob.getvalue()


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"policy_kwargs": _pickled(1)}, "'policy_kwargs' is a pickled object"),
        ({"policy_class": _pickled(1) | {"__module__": "evil"}}, "from module 'evil'"),
        ({"replay_buffer_class": _pickled(1) | {"__module__": "evil"}}, "unknown module 'evil'"),
        ({"policy_class": {":serialized:": "!!"}}, "'policy_class' is not a readable pickle"),
        ({"policy_class": None}, "with a policy class"),
        ({"observation_space": "Box"}, "records no observation_space"),
        ({"action_space": {":type:": "x", ":serialized:": ""}}, "action_space cannot be read"),
    ],
)
def test_bad_data_entries_are_refused_naming_the_file_and_entry(data, message):
    with pytest.raises(sb3zip.AgentFileError, match=message) as error:
        sb3zip.read(_with_data(_cable_zip(), _cable_data() | data), name=NAME)
    assert str(error.value).startswith(NAME)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"not a zip", "is not an SB3 zip"),
        (_zip({"policy.pth": b""}), "no 'data'"),
        (_zip({"data": b"{}"}), "no 'policy.pth'"),
        (_zip({"data": b"[1]", "policy.pth": b""}), "'data' is a JSON list"),
        (_zip({"data": b"{", "policy.pth": b""}), "'data' is not JSON"),
    ],
)
def test_malformed_zips_are_one_error_naming_the_file(content, message):
    with pytest.raises(sb3zip.AgentFileError, match=message) as error:
        sb3zip.validate(content, name=NAME)
    assert str(error.value).startswith(NAME)


def _mutate(content: bytes, kind: str, position: int, value: int) -> bytes:
    """One of the hostile or damaged variants of the zip ``content`` the fuzz test draws."""
    members = _members(content)
    names = sorted(members)
    if kind == "truncate":
        return content[: position % len(content)]
    if kind == "flip":
        blob = bytearray(content)
        blob[position % len(blob)] ^= value or 1
        return bytes(blob)
    if kind == "drop":
        return _zip({k: v for k, v in members.items() if k != names[position % len(names)]})
    if kind == "declare":
        return _declare_size(content, names[position % len(names)], (1 << 28) + 1 + value)
    if kind == "pickle":
        return _zip(members | {"policy.pth": cloudpickle.dumps(_Payload(MARKER))})
    data = json.loads(members["data"])
    if kind == "unknown key":
        data[f"entry_{value}"] = _pickled(value)
    else:  # a JSON value of the wrong type in place of an entry (or of the whole data)
        wrong = [None, value, "x", [value], {"x": value}, True][value % 6]
        key = sorted(data)[position % len(data)]
        data = wrong if position % 7 == 0 else data | {key: wrong}
    return _zip(members | {"data": json.dumps(data).encode()})


MARKER = Path(tempfile.gettempdir()) / "vsenvs-fuzz-payload-ran"
KINDS = ("truncate", "flip", "drop", "declare", "pickle", "unknown key", "wrong type")
#: Mutations that always make the file unloadable (dropping a member only if it is required).
INVALID = {"declare", "pickle", "unknown key"}


@pytest.mark.filterwarnings("ignore:Detected pickle protocol")
@settings(max_examples=300, derandomize=True, deadline=None)
@given(
    kind=st.sampled_from(KINDS),
    position=st.integers(0, 1 << 20),
    value=st.integers(0, 255),
    method=st.sampled_from([zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED, zipfile.ZIP_LZMA]),
)
def test_fuzzed_zips_end_in_the_one_error_naming_the_file(kind, position, value, method):
    content = _mutate(CONTENTS[method], kind, position, value)
    try:
        agent = sb3zip.validate(content, name=NAME)
    except sb3zip.AgentFileError as error:
        assert str(error).startswith(f"{NAME}: "), error
        assert not MARKER.exists()
        return
    names = sorted(_members(CONTENT))
    dropped = names[position % len(names)] if kind == "drop" else None
    assert kind not in INVALID and dropped not in sb3zip.REQUIRED, (kind, dropped)
    assert agent.algo == "ppo"


CONTENT = _cable_zip()
#: The shipped zip (stored, as SB3 writes it) and recompressed, so flips hit compressed streams.
CONTENTS = {
    method: _zip(_members(CONTENT), method)
    for method in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED, zipfile.ZIP_LZMA)
}
_DIGEST = "0" * 64


@settings(
    max_examples=200,
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(
    manifest=st.one_of(
        st.recursive(
            st.none() | st.booleans() | st.integers() | st.text(max_size=5),
            lambda inner: (
                st.lists(inner, max_size=3)
                | st.dictionaries(st.sampled_from(["sha256", "x", "a.zip"]), inner, max_size=3)
            ),
            max_leaves=6,
        ).map(lambda value: json.dumps(value).encode()),
        st.binary(max_size=40),
        st.tuples(st.integers(0, 80), st.integers(0, 255)).map(
            lambda cut: (
                json.dumps({"sha256": {"a.zip": _DIGEST}}).encode()[: cut[0]] + bytes([cut[1]])
            )
        ),
    )
)
def test_fuzzed_manifests_end_in_a_manifest_error_naming_it(manifest):
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / agents.MANIFEST
        path.write_bytes(manifest)
        try:
            listed = agents.read_manifest(Path(folder))
        except agents.ManifestError as error:
            assert str(error).startswith(str(path)), error
            return
        assert all(isinstance(k, str) and len(v) == 64 for k, v in listed.items())
        assert agents.shipped_zips(Path(folder), CABLE) == {}
