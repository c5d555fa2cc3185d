"""Agent files and team folders load without unpickling anything unless trusted; saves are crash-safe."""

import base64
import json
import os
import warnings
import zipfile
from pathlib import Path

import cloudpickle
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from helpers import counting_team
from toy_envs import CountingEnv

from sb3_fdmarl import FDMARL, CommA2C, LstmCommPolicy
from sb3_fdmarl.safe_loading import UnsafeFileError, decode_space, decode_value, encode_space, encode_value
from zoo.callbacks import TeamCheckpointCallback, latest_checkpoint
from zoo.utils import linear_schedule


class WriteFileWhenUnpickled:
    """Unpickling this writes ``path``: the stand-in for code hidden in a shared agent file."""

    def __init__(self, path: Path):
        self.path = path

    def __reduce__(self):
        return (Path.write_text, (self.path, "pwned"))


def _env_fn():
    return CountingEnv(max_steps=5, short_life=2)


def _saved_team(tmp_path: Path, **agent_kwargs) -> tuple[FDMARL, Path]:
    team = counting_team(n_envs=2, **agent_kwargs)
    team.learn(40)
    team.save(tmp_path / "team")
    return team, tmp_path / "team"


def _rewrite_data(zip_path: Path, edit) -> None:
    """Rewrite the ``data`` JSON of an SB3 zip in place with ``edit(data)``."""
    with zipfile.ZipFile(zip_path) as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    data = json.loads(members["data"])
    edit(data)
    members["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(zip_path, "w") as archive:
        for name, content in members.items():
            archive.writestr(name, content)


def _serialized(obj) -> dict:
    return {":type:": str(type(obj)), ":serialized:": base64.b64encode(cloudpickle.dumps(obj)).decode()}


@pytest.fixture
def no_unpickling(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("cloudpickle.loads was called")

    monkeypatch.setattr(cloudpickle, "loads", refuse)


def test_team_and_agent_files_load_without_unpickling(tmp_path, no_unpickling):
    team, folder = _saved_team(tmp_path, learning_rate=linear_schedule(1e-3))
    loaded = FDMARL.load(folder, _env_fn)
    for agent_id, agent in team.agents.items():
        other = loaded.agents[agent_id]
        loaded_state = other.policy.state_dict()
        for name, value in agent.policy.state_dict().items():
            assert th.equal(value, loaded_state[name]), name
        assert other.observation_space == agent.observation_space and other.action_space == agent.action_space
        assert other.policy_class is agent.policy_class and other.policy_kwargs == agent.policy_kwargs
        assert other.lr_schedule(0.25) == pytest.approx(agent.lr_schedule(0.25)) == pytest.approx(2.5e-4)
    standalone = CommA2C.load(folder / "long.zip")
    assert standalone.num_timesteps == team.agents["long"].num_timesteps
    loaded.learn(20, reset_num_timesteps=False)  # a safely loaded team trains on


def test_crafted_entry_is_refused_untrusted_and_runs_only_when_trusted(tmp_path):
    _, folder = _saved_team(tmp_path)
    marker = tmp_path / "written_by_the_file"
    _rewrite_data(folder / "long.zip", lambda data: data.update(innocent_looking=_serialized(WriteFileWhenUnpickled(marker))))
    with pytest.raises(UnsafeFileError, match=r"long\.zip: entry 'innocent_looking' is a pickled object.*trusted=True"):
        CommA2C.load(folder / "long.zip")
    with pytest.raises(ValueError, match="innocent_looking"):
        FDMARL.load(folder, _env_fn)
    assert not marker.exists()
    CommA2C.load(folder / "long.zip", trusted=True)
    assert marker.read_text() == "pwned"


def test_a_pickled_setting_is_replaced_by_its_safe_description(tmp_path):
    team, folder = _saved_team(tmp_path)
    marker = tmp_path / "written_by_the_file"
    _rewrite_data(folder / "long.zip", lambda data: data.update(policy_kwargs=_serialized(WriteFileWhenUnpickled(marker))))
    agent = CommA2C.load(folder / "long.zip")
    assert not marker.exists() and agent.policy_kwargs == team.agents["long"].policy_kwargs


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda data: data.pop("safe_settings"), "has no 'safe_settings'.*older sb3_fdmarl.*trusted=True"),
        (
            lambda data: data["safe_settings"]["attributes"]["policy_kwargs"].update(activation_fn={"__class__": "os.system"}),
            r"policy_kwargs.*names class 'os.system', not in the safe list",
        ),
        (
            lambda data: data["safe_settings"]["attributes"].update(policy_class={"__policy__": "EvilPolicy"}),
            r"entry 'policy_class'.*not a built-in policy",
        ),
        (
            lambda data: data["safe_settings"]["attributes"]["observation_space"].update(__space__="Graph"),
            "unknown space type 'Graph'",
        ),
    ],
)
def test_tampered_safe_settings_are_refused(tmp_path, edit, message):
    _, folder = _saved_team(tmp_path)
    _rewrite_data(folder / "long.zip", edit)
    with pytest.raises(UnsafeFileError, match=message):
        CommA2C.load(folder / "long.zip")


def test_custom_classes_need_trust(tmp_path):
    team = FDMARL(
        "MlpCommPolicy",
        _env_fn,
        comm_dim=2,
        policy_kwargs=dict(net_arch=[8], activation_fn=th.nn.Softplus),
        agent_kwargs=dict(n_steps=5),
    )
    team.save(tmp_path / "team")
    with pytest.raises(
        UnsafeFileError,
        match=r"agent 'long'.*long.zip: entry 'policy_kwargs'\['activation_fn'\] is class torch.nn.*Softplus.*trusted=True",
    ):
        FDMARL.load(tmp_path / "team", _env_fn)
    loaded = FDMARL.load(tmp_path / "team", _env_fn, trusted=True)
    assert loaded.agents["long"].policy_kwargs["activation_fn"] is th.nn.Softplus


@pytest.mark.parametrize(
    "space",
    [
        spaces.Box(-np.inf, np.inf, (3, 2), np.float32),
        spaces.Box(0, 255, (4, 4, 3), np.uint8),
        spaces.Discrete(5, start=-2),
        spaces.MultiDiscrete([3, 4]),
        spaces.MultiBinary(6),
        spaces.Dict({"obs": spaces.Box(0, 1, (2,)), "inbox": spaces.Box(-1, 1, (4,))}),
    ],
)
def test_spaces_round_trip_through_json(space):
    encoded = json.loads(json.dumps(encode_space(space)))
    assert decode_space(encoded, "test") == space


def test_unknown_objects_are_marked_unsafe():
    encoded = encode_value({"fn": lambda x: x, "n": 3})
    assert encoded["n"] == 3 and "__unsafe__" in encoded["fn"]
    with pytest.raises(UnsafeFileError, match=r"x\['fn'\] is <function"):
        decode_value(encoded, "x")


def _edit_manifest(folder: Path, **changes) -> None:
    manifest = json.loads((folder / "manifest.json").read_text())
    manifest.update(changes)
    (folder / "manifest.json").write_text(json.dumps(manifest))


@pytest.mark.parametrize(
    "changes, message",
    [
        (
            dict(agent_files={"long": "../long.zip", "short": "short.zip", "box": "box.zip"}),
            r"agent_files\['long'\] = '../long.zip' is not allowed",
        ),
        (dict(agent_files={"long": "/etc/passwd", "short": "short.zip", "box": "box.zip"}), r"'/etc/passwd' is not allowed"),
        (dict(agent_files={"long": "long.zip"}), "one file per agent"),
        (dict(comm_dim="2"), r"field 'comm_dim' must be an integer >= 0, got '2'"),
        (dict(n_envs=0), r"field 'n_envs' must be an integer >= 1, got 0"),
        (dict(possible_agents=["long", "long"]), "possible_agents must be distinct strings"),
        (dict(format="other/9"), "unsupported team format 'other/9'"),
    ],
)
def test_manifest_is_validated(tmp_path, changes, message):
    _, folder = _saved_team(tmp_path)
    _edit_manifest(folder, **changes)
    with pytest.raises(ValueError, match=message):
        FDMARL.load(folder, _env_fn)


def test_agent_file_linked_out_of_the_folder_is_refused(tmp_path):
    _, folder = _saved_team(tmp_path)
    os.replace(folder / "long.zip", tmp_path / "elsewhere.zip")
    (folder / "long.zip").symlink_to(tmp_path / "elsewhere.zip")
    with pytest.raises(ValueError, match=r"agent_files\['long'\] = 'long.zip' is not allowed"):
        FDMARL.load(folder, _env_fn)


def test_manifest_that_is_not_json_is_refused(tmp_path):
    _, folder = _saved_team(tmp_path)
    (folder / "manifest.json").write_text("{not json")
    with pytest.raises(ValueError, match="manifest.json is not valid JSON"):
        FDMARL.load(folder, _env_fn)


def test_a_missing_folder_a_file_and_a_truncated_zip_are_named(tmp_path):
    with pytest.raises(ValueError, match="no saved team at .*nowhere: the folder does not exist"):
        FDMARL.load(tmp_path / "nowhere", _env_fn)
    _, folder = _saved_team(tmp_path)
    with pytest.raises(ValueError, match="long.zip is a file, not a saved team"):
        FDMARL.load(folder / "long.zip", _env_fn)
    content = (folder / "long.zip").read_bytes()
    for length in (len(content) // 2, len(content) - 10):  # a half file opens as one of the torch archives inside
        (folder / "long.zip").write_bytes(content[:length])
        with pytest.raises(UnsafeFileError, match="cannot load agent 'long' onto this env: .*long.zip .*truncated or damaged"):
            FDMARL.load(folder, _env_fn)


def _fail_on_second_agent(monkeypatch):
    original, calls = CommA2C.save, []

    def failing_save(self, path, *args, **kwargs):
        calls.append(path)
        if len(calls) == 2:
            raise KeyboardInterrupt("killed mid-save")
        original(self, path, *args, **kwargs)

    monkeypatch.setattr(CommA2C, "save", failing_save)


def test_a_failure_mid_save_keeps_the_previous_save(tmp_path, monkeypatch):
    team, folder = _saved_team(tmp_path)
    saved_steps = team.num_timesteps
    team.learn(20, reset_num_timesteps=False)
    _fail_on_second_agent(monkeypatch)
    with pytest.raises(KeyboardInterrupt):
        team.save(folder)
    monkeypatch.undo()
    assert FDMARL.load(folder, _env_fn).num_timesteps == saved_steps
    team.save(folder)
    assert FDMARL.load(folder, _env_fn).num_timesteps == team.num_timesteps
    assert sorted(path.name for path in tmp_path.iterdir()) == ["team"]  # no temporary folder left behind


def test_resume_never_picks_a_checkpoint_killed_mid_save(tmp_path, monkeypatch):
    team = counting_team(n_envs=2)
    checkpoints = tmp_path / "checkpoints"
    team.learn(40, callback=TeamCheckpointCallback(save_freq=20, save_path=str(checkpoints)))
    newest = latest_checkpoint(str(checkpoints))
    assert newest is not None and newest[0] == 40
    _fail_on_second_agent(monkeypatch)
    with pytest.raises(KeyboardInterrupt):
        team.learn(20, reset_num_timesteps=False, callback=TeamCheckpointCallback(save_freq=20, save_path=str(checkpoints)))
    monkeypatch.undo()
    assert latest_checkpoint(str(checkpoints)) == newest
    FDMARL.load(newest[1], _env_fn)


def test_agent_file_object_loads_untrusted(tmp_path, no_unpickling):
    team, folder = _saved_team(tmp_path)
    with open(folder / "short.zip", "rb") as file:
        agent = CommA2C.load(file)
    assert agent.num_timesteps == team.agents["short"].num_timesteps


def _lstm_team(policy_kwargs: dict | None = None) -> FDMARL:
    return FDMARL(
        "LstmCommPolicy",
        _env_fn,
        n_envs=2,
        comm_dim=2,
        seed=0,
        policy_kwargs=dict(net_arch=[8], **(policy_kwargs or {})),
        agent_kwargs=dict(n_steps=4),
    )


@pytest.mark.parametrize("trusted", [False, True])
def test_lstm_agent_saved_with_the_old_shared_default_loads_with_its_shared_lstm(tmp_path, monkeypatch, trusted):
    # A file of the version whose LstmCommPolicy defaulted to one shared LSTM: its policy_kwargs lack the flag.
    monkeypatch.setitem(LstmCommPolicy.__init__.__kwdefaults__, "share_features_extractor", True)
    old = _lstm_team()
    old.learn(16)
    agent_id = old.possible_agents[0]
    assert "share_features_extractor" not in old.agents[agent_id].policy_kwargs
    assert old.agents[agent_id].policy.share_features_extractor
    old.agents[agent_id].save(tmp_path / "old.zip")
    monkeypatch.undo()

    with pytest.warns(UserWarning, match="loaded with the shared LSTM it was trained with"):
        loaded = CommA2C.load(tmp_path / "old.zip", trusted=trusted)
    assert loaded.policy.pi_features_extractor is loaded.policy.vf_features_extractor
    assert loaded.policy_kwargs["share_features_extractor"] is True
    saved_optimizer = old.agents[agent_id].policy.optimizer.state_dict()["state"]
    loaded_optimizer = loaded.policy.optimizer.state_dict()["state"]
    assert saved_optimizer.keys() == loaded_optimizer.keys()
    for index, state in saved_optimizer.items():
        assert th.equal(state["square_avg"], loaded_optimizer[index]["square_avg"])
    observation = loaded.observation_space.sample()
    assert np.array_equal(
        old.agents[agent_id].policy.predict_values(loaded.policy.obs_to_tensor(observation)[0]).detach(),
        loaded.policy.predict_values(loaded.policy.obs_to_tensor(observation)[0]).detach(),
    )
    loaded.save(tmp_path / "resaved.zip")  # the flag is stored now: no guess, no warning
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert CommA2C.load(tmp_path / "resaved.zip", trusted=trusted).policy.share_features_extractor


def test_lstm_team_saved_before_the_default_change_resumes_training(tmp_path, monkeypatch):
    monkeypatch.setitem(LstmCommPolicy.__init__.__kwdefaults__, "share_features_extractor", True)
    old = _lstm_team()
    old.learn(16)
    old.save(tmp_path / "team")
    monkeypatch.undo()
    with pytest.warns(UserWarning, match="shared one LSTM"):
        team = FDMARL.load(tmp_path / "team", env_fn=_env_fn)
    team.learn(16, reset_num_timesteps=False)
    assert team.num_timesteps == 32


def test_lstm_agent_with_separate_lstms_loads_without_a_layout_guess(tmp_path):
    team = _lstm_team()
    team.learn(16)
    agent = team.agents[team.possible_agents[0]]
    agent.save(tmp_path / "new.zip")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        loaded = CommA2C.load(tmp_path / "new.zip")
    assert loaded.policy.pi_features_extractor is not loaded.policy.vf_features_extractor
