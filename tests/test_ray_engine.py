"""``engine="ray"``: every agent in a Ray actor of its own, on the two-node test cluster."""

import functools
import gc
import json
import os
import shutil
import signal

import numpy as np
import pytest
import torch as th
import yaml
from stable_baselines3.common.callbacks import BaseCallback

from sb3_fdmarl import FDMARL
from sb3_fdmarl.agent_inputs import INBOX_KEY, OBS_KEY
from sb3_fdmarl.envs import traffic_junction_v1
from sb3_fdmarl.envs.registry import make
from sb3_fdmarl.policies import CommActorCriticPolicy
from sb3_fdmarl.team.ray_engine import RayOptions

pytestmark = pytest.mark.xdist_group("ray")  # one xdist worker drives the cluster

TRAFFIC_JUNCTION = functools.partial(traffic_junction_v1.parallel_env, difficulty="easy")
SPEAKER_LISTENER = functools.partial(make, "simple_speaker_listener_v4")
SETTINGS = dict(n_envs=4, comm_dim=8, seed=3, agent_kwargs=dict(n_steps=5))
ON_THE_CLUSTER = dict(num_cpus=0)  # the test cluster has one CPU per node: the actors reserve none


@pytest.fixture(scope="module")
def cluster(ray_address):
    import ray

    ray.init(address=ray_address, include_dashboard=False)
    yield ray
    ray.shutdown()


def _parameters(team: FDMARL) -> dict[str, th.Tensor]:
    return {f"{a}.{k}": v for a, agent in team.agents.items() for k, v in agent.policy.state_dict().items()}


@pytest.mark.parametrize("env_fn", [TRAFFIC_JUNCTION, SPEAKER_LISTENER], ids=["traffic_junction", "speaker_listener"])
def test_three_updates_on_actors_equal_the_loop_engine(cluster, env_fn, tmp_path):
    n_updates = 3
    loop = FDMARL("MlpCommPolicy", env_fn, engine="loop", **SETTINGS).learn(n_updates * 4 * 5)
    remote = FDMARL("MlpCommPolicy", env_fn, engine="ray", engine_options=ON_THE_CLUSTER, **SETTINGS)
    remote.learn(n_updates * 4 * 5)
    remote.save(tmp_path / "team")
    back = FDMARL.load(tmp_path / "team", env_fn, engine="loop")
    assert back.num_timesteps == loop.num_timesteps == n_updates * 4 * 5
    before, ours, theirs = _parameters(FDMARL("MlpCommPolicy", env_fn, **SETTINGS)), _parameters(back), _parameters(loop)
    assert ours.keys() == theirs.keys()
    assert any(not th.equal(before[name], theirs[name]) for name in theirs)  # the updates changed the parameters
    for name in theirs:
        assert th.allclose(ours[name], theirs[name], atol=1e-5, rtol=0), (name, (ours[name] - theirs[name]).abs().max())


def test_an_actor_receives_only_its_own_agents_inputs_and_rewards(cluster):
    team = FDMARL("MlpCommPolicy", TRAFFIC_JUNCTION, engine="ray", engine_options=ON_THE_CLUSTER, **SETTINGS)
    calls, steps = [], []
    call_all, step = team.engine.call_all, team.vec_env.step

    def recording_call_all(method, *args, per_agent=None):
        calls.append((method, args, per_agent))
        return call_all(method, *args, per_agent=per_agent)

    def recording_step(actions):
        steps.append(step(actions))
        return steps[-1]

    team.engine.call_all, team.vec_env.step = recording_call_all, recording_step
    reset = team.vec_env.reset
    team.vec_env.reset = lambda seed=None: steps.append(reset(seed=seed)) or steps[-1]
    team.learn(2 * 4 * 5)

    step_calls = [per_agent for method, _, per_agent in calls if method == "step"]
    assert len(step_calls) == 10 and len(steps) == 11  # the reset, then one env step per call
    acted: dict[str, np.ndarray] = {}  # where each agent acted at the previous step
    for t, per_agent in enumerate(step_calls):
        assert set(per_agent) == set(team.possible_agents)
        for slot, agent_id in enumerate(team.possible_agents):
            transition, inputs, _, active, _ = per_agent[agent_id]
            assert set(inputs) == {OBS_KEY, INBOX_KEY}  # its observation and its inbox, nothing else
            np.testing.assert_array_equal(inputs[OBS_KEY], steps[t].observations[agent_id])
            assert inputs[INBOX_KEY].shape == (4, (len(team.possible_agents) - 1) * 8)
            if transition is not None:  # the previous step's rewards: its own
                own = np.where(acted[agent_id], steps[t].rewards[slot], 0.0)
                np.testing.assert_allclose(transition.rewards, own, rtol=1e-6)
            acted[agent_id] = active
    for method, args, per_agent in calls:  # nothing but the step counts goes to every actor alike
        if per_agent is None:
            assert all(isinstance(arg, int | type(None)) for arg in args), (method, args)


def test_the_driver_holds_no_agents_parameters(cluster):
    gc.collect()
    policies_before = sum(isinstance(obj, CommActorCriticPolicy) for obj in gc.get_objects())
    team = FDMARL("MlpCommPolicy", TRAFFIC_JUNCTION, engine="ray", engine_options=ON_THE_CLUSTER, **SETTINGS)
    team.learn(20)
    gc.collect()
    assert team.agents == {}
    assert sum(isinstance(obj, CommActorCriticPolicy) for obj in gc.get_objects()) == policies_before
    with pytest.raises(ValueError, match="each agent's parameters stay in its own actor: save the team"):
        team.predict({agent_id: np.zeros(3) for agent_id in team.possible_agents})


def test_a_saved_team_goes_on_training_on_actors(cluster, tmp_path):
    team = FDMARL("MlpCommPolicy", TRAFFIC_JUNCTION, engine="ray", engine_options=ON_THE_CLUSTER, **SETTINGS)
    team.learn(20)
    team.save(tmp_path / "team")
    local = FDMARL("MlpCommPolicy", TRAFFIC_JUNCTION, engine="loop", **SETTINGS).learn(20)
    local.save(tmp_path / "local")
    manifests = [json.loads((tmp_path / name / "manifest.json").read_text()) for name in ("team", "local")]
    assert manifests[0] == manifests[1]  # the same folder, whichever engine wrote it
    resumed = FDMARL.load(tmp_path / "team", TRAFFIC_JUNCTION, engine="ray", engine_options=ON_THE_CLUSTER)
    resumed.learn(20, reset_num_timesteps=False)
    assert resumed.num_timesteps == 40
    resumed.save(tmp_path / "team")
    assert json.loads((tmp_path / "team" / "manifest.json").read_text())["num_timesteps"] == 40


def test_bad_engine_options_are_rejected_early():
    with pytest.raises(ValueError, match=r"unknown engine_options \['cpus'\] for engine='ray'; allowed: \('address'"):
        RayOptions.from_dict({"cpus": 1})
    with pytest.raises(ValueError, match="max_restarts must be an integer >= 0, got 1.5"):
        RayOptions.from_dict({"max_restarts": 1.5})
    with pytest.raises(ValueError, match="num_cpus must be a number >= 0, got -1"):
        RayOptions.from_dict({"num_cpus": -1})
    with pytest.raises(ValueError, match="scheduling_strategy must be 'SPREAD' or 'DEFAULT', got 'PACK'"):
        RayOptions.from_dict({"scheduling_strategy": "PACK"})
    with pytest.raises(ValueError, match=r"engine_options are options of engine='ray', got \['num_cpus'\]"):
        FDMARL("MlpCommPolicy", TRAFFIC_JUNCTION, engine="loop", engine_options={"num_cpus": 1})


def test_the_zoo_trains_evaluates_and_resumes_on_actors(ray_address, tmp_path):
    from tests.test_zoo import TINY, check_ok, progress_timesteps, run_zoo

    options = ["-params", *TINY[1:4], "engine_options:{num_cpus: 0}", *TINY[4:]]
    folder = tmp_path / "fdmarl" / "traffic_junction_v1-easy_1"
    common = ["--eval-freq", "64", "--eval-episodes", "2", "--save-freq", "64", "-f", str(tmp_path), "--verbose", "0"]
    zoo_args = ["--algo", "fdmarl", "--env", "traffic_junction_v1-easy", "-n", "128", "--ray-address", ray_address]
    check_ok(run_zoo("train", *zoo_args, *common, *options))
    assert (folder / "team" / "manifest.json").is_file() and (folder / "evaluations.npz").is_file()
    for agent in ("car_0", "car_4"):  # each actor wrote its own agent's logs into the run folder
        assert progress_timesteps(folder / "agents" / agent / "progress.csv").max() == 128
    assert yaml.safe_load((folder / "traffic_junction_v1-easy" / "config.yml").read_text())["engine"] == "ray"
    shutil.rmtree(folder / "team")  # as if killed after its last checkpoint
    check_ok(run_zoo("train", "--resume", str(folder)))
    assert (folder / "team" / "manifest.json").is_file()


class KillOneActor(BaseCallback):
    """SIGKILL the process of one agent's actor once the team has taken ``at`` env steps."""

    def __init__(self, agent_id: str, at: int):
        super().__init__()
        self.agent_id, self.at, self.killed_at = agent_id, at, None

    def _on_step(self) -> bool:
        if self.killed_at is None and self.num_timesteps >= self.at:
            import ray

            os.kill(ray.get(self.model.engine.actors[self.agent_id].pid.remote()), signal.SIGKILL)
            self.killed_at = self.num_timesteps
        return True


def test_a_killed_actor_is_restarted_from_the_last_checkpoint_and_the_run_finishes(cluster, tmp_path):
    from zoo.callbacks import TeamCheckpointCallback

    save_freq, total = 40, 200
    team = FDMARL("MlpCommPolicy", TRAFFIC_JUNCTION, engine="ray", engine_options=ON_THE_CLUSTER, **SETTINGS)
    killer = KillOneActor("car_2", at=100)
    team.learn(total, callback=[TeamCheckpointCallback(save_freq, str(tmp_path)), killer])
    assert team.num_timesteps >= total and killer.killed_at is not None
    [(died_at, restarted_from)] = team.engine.restarts
    assert killer.killed_at <= died_at <= killer.killed_at + 20  # noticed within a step (one rollout: 20 env steps)
    assert 0 < died_at - restarted_from <= save_freq + 20  # at most one checkpoint interval lost
    team.save(tmp_path / "team")
    assert FDMARL.load(tmp_path / "team", TRAFFIC_JUNCTION).num_timesteps == team.num_timesteps


def test_an_actor_dying_without_a_save_is_a_clear_error(cluster):
    team = FDMARL("MlpCommPolicy", TRAFFIC_JUNCTION, engine="ray", engine_options=ON_THE_CLUSTER, **SETTINGS)
    with pytest.raises(RuntimeError, match="died at .* env steps and the team has no save to restart from"):
        team.learn(100, callback=KillOneActor("car_0", at=40))


def test_env_runners_step_the_copies_as_one_process_does(cluster):
    from sb3_fdmarl.envs.batched import batched_env
    from sb3_fdmarl.envs.remote_batched import RemoteBatchedEnv

    n_envs = 5
    local = batched_env([TRAFFIC_JUNCTION() for _ in range(n_envs)])
    remote = RemoteBatchedEnv([TRAFFIC_JUNCTION() for _ in range(n_envs)], TRAFFIC_JUNCTION, n_runners=2, num_cpus=0)
    assert remote.bounds.tolist() == [0, 3, 5]
    batches = [(local.reset(seed=11), remote.reset(seed=11))]
    rng = np.random.default_rng(0)
    for _ in range(60):  # past the first episode ends (auto-resets)
        actions = {agent_id: rng.integers(2, size=n_envs) for agent_id in local.possible_agents}
        batches.append((local.step(actions), remote.step(actions)))
    assert any(step.episode_ended.any() for step, _ in batches[1:])
    for ours, theirs in batches:
        for name in ours._fields:
            a, b = getattr(ours, name), getattr(theirs, name)
            if isinstance(a, dict):
                assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k], equal_nan=True) for k in a), name
            else:
                assert (a is None and b is None) or np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), name


def test_a_team_trains_on_env_runners_as_in_one_process(cluster):
    kwargs = dict(SETTINGS, n_envs=4, engine="loop")
    local = FDMARL("MlpCommPolicy", TRAFFIC_JUNCTION, **kwargs).learn(60)
    remote = FDMARL("MlpCommPolicy", TRAFFIC_JUNCTION, env_runners=2, **kwargs).learn(60)
    ours, theirs = _parameters(remote), _parameters(local)
    assert all(th.allclose(ours[name], theirs[name], atol=1e-6, rtol=0) for name in theirs)
    with pytest.raises(ValueError, match="env_runners must be an integer from 0 to n_envs=4, got 5"):
        FDMARL("MlpCommPolicy", TRAFFIC_JUNCTION, env_runners=5, **kwargs)


def test_restarts_are_limited_and_refused_for_private_senders(cluster, tmp_path):
    from zoo.callbacks import TeamCheckpointCallback

    limited = FDMARL(
        "MlpCommPolicy", TRAFFIC_JUNCTION, engine="ray", engine_options=dict(ON_THE_CLUSTER, max_restarts=0), **SETTINGS
    )
    with pytest.raises(RuntimeError, match=r"after 0 restart\(s\) already \(engine_options max_restarts=0\)"):
        limited.learn(100, callback=[TeamCheckpointCallback(20, str(tmp_path / "a")), KillOneActor("car_1", at=60)])
    private = dict(SETTINGS, agent_kwargs=dict(n_steps=5, message_noise_multiplier=1.0))
    team = FDMARL("MlpCommPolicy", TRAFFIC_JUNCTION, engine="ray", engine_options=ON_THE_CLUSTER, **private)
    with pytest.raises(RuntimeError, match=r"send private messages, and a restart from the last save would not count"):
        team.learn(100, callback=[TeamCheckpointCallback(20, str(tmp_path / "b")), KillOneActor("car_1", at=60)])
