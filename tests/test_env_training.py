"""Training smoke on every registered env id, and the Traffic Junction arrival curriculum during training."""

import functools

import numpy as np
import pytest
import torch as th
from stable_baselines3 import A2C
from stable_baselines3.common.callbacks import BaseCallback

from sb3_fdmarl import FDMARL, evaluate_team
from sb3_fdmarl.curriculum import ArrivalCurriculumCallback
from sb3_fdmarl.envs.registry import SHIPPED_IDS, make, registered_ids
from sb3_fdmarl.torch_layers import SmallCnnExtractor

TINY_AGENT = dict(n_steps=5)
ENV_KWARGS = {"cleanup": dict(max_cycles=50)}
POLICY_KWARGS = {"cleanup": dict(features_extractor_class=SmallCnnExtractor, net_arch=[])}
# per-agent cost grows with the number of agents
TIMESTEPS = {"cleanup": 400, "traffic_junction-hard": 1000, "traffic_junction_v1-hard": 1000}
# SMAX steps through JAX (about 20 ms a lock-step step here); 30 updates of 10 steps cover the smoke
TIMESTEPS.update({env_id: 300 for env_id in SHIPPED_IDS if env_id.startswith("smax")})
DEFAULT_TIMESTEPS = 2000
BUFFER_FIELDS = (
    "rewards",
    "values",
    "log_probs",
    "returns",
    "advantages",
    "comm_rewards",
    "influence_rewards",
    "comm_returns",
    "comm_advantages",
    "messages",
)


def env_fn(env_id: str, **overrides):
    return functools.partial(make, env_id, **{**ENV_KWARGS.get(env_id, {}), **overrides})


def tiny_team(make_env, comm_dim: int = 4, seed: int = 0, policy_kwargs=None) -> FDMARL:
    return FDMARL(
        "MlpCommPolicy",
        make_env,
        n_envs=2,
        comm_dim=comm_dim,
        seed=seed,
        policy_kwargs=policy_kwargs or dict(net_arch=[16]),
        agent_kwargs=TINY_AGENT,
    )


class RateRecorder(BaseCallback):
    """Record every training env copy's arrival rate after each lock-step env step."""

    def __init__(self) -> None:
        super().__init__()
        self.rates: list[list[float]] = []

    def _on_step(self) -> bool:
        self.rates.append([env.unwrapped.arrival_rate for env in self.model.envs])
        return True


def test_every_registered_id_is_covered():
    expected = {f"traffic_junction{v}-{level}" for v in ("", "_v1") for level in ("easy", "medium", "hard")}
    expected |= {"cleanup", "grid_meet-8x8", "simple_speaker_listener_v4", "simple_reference_v3"}
    assert expected <= set(registered_ids())


@pytest.mark.parametrize("env_id", SHIPPED_IDS)
def test_training_smoke(env_id):
    make_env = env_fn(env_id)
    team = tiny_team(make_env, policy_kwargs=POLICY_KWARGS.get(env_id))
    total = TIMESTEPS.get(env_id, DEFAULT_TIMESTEPS)
    team.learn(total)
    assert team.num_timesteps >= total
    for agent_id, agent in team.agents.items():
        buffer = agent.rollout_buffer
        assert buffer.full
        for name in BUFFER_FIELDS:
            assert np.all(np.isfinite(getattr(buffer, name))), f"{env_id}: {agent_id}'s buffer.{name} is not finite"
        assert all(th.isfinite(param).all() for param in agent.policy.parameters()), f"{env_id}: {agent_id} has NaN weights"
    result = evaluate_team(team, make_env, n_episodes=1, seed=0)
    assert np.isfinite(result["episode_return"]["mean"])
    assert result["episode_length"]["mean"] >= 1
    assert all(np.isfinite(summary["mean"]) for summary in result["agent_returns"].values())
    if env_id.startswith("traffic_junction"):
        assert result["metrics"]["success"]["mean"] in (0.0, 1.0)


def test_curriculum_raises_arrival_rate_during_training():
    make_env = env_fn("traffic_junction-easy", p_arrive=(0.1, 0.3))
    team = tiny_team(make_env, comm_dim=0)
    recorder = RateRecorder()
    team.learn(200, callback=[ArrivalCurriculumCallback(curriculum_fraction=(0.0, 0.5)), recorder])
    rates = np.array(recorder.rates)
    assert rates.shape == (100, 2)
    np.testing.assert_allclose(rates[:, 0], rates[:, 1])  # every env copy follows the same schedule
    assert rates[0, 0] == pytest.approx(0.1 + 0.2 * 2 / 100)  # after the first lock-step step (2 env copies)
    assert np.all(np.diff(rates[:, 0]) >= 0) and np.any(np.diff(rates[:, 0]) > 0)
    assert rates[48, 0] < 0.3  # 98 of the 100 timesteps of the span
    assert rates[49, 0] == pytest.approx(0.3) and rates[-1, 0] == pytest.approx(0.3)  # done at half of training


def test_curriculum_in_absolute_timesteps_and_fixed_rate_before_it():
    team = tiny_team(env_fn("traffic_junction-easy"), comm_dim=0)
    recorder = RateRecorder()
    team.learn(100, callback=[ArrivalCurriculumCallback(curriculum_timesteps=(1000, 2000)), recorder])
    assert np.all(np.array(recorder.rates) == 0.1)  # the level's start rate, untouched before s0


def test_curriculum_rejects_envs_without_a_curriculum():
    team = tiny_team(env_fn("grid_meet-8x8"), comm_dim=0)
    with pytest.raises(ValueError, match="set_training_progress"):
        team.learn(10, callback=ArrivalCurriculumCallback())
    team = tiny_team(env_fn("traffic_junction-easy", curriculum_steps=(0, 100)), comm_dim=0)
    with pytest.raises(ValueError, match="curriculum_steps"):
        team.learn(10, callback=ArrivalCurriculumCallback())
    with pytest.raises(ValueError, match="team callback"):
        A2C("MlpPolicy", "CartPole-v1", n_steps=5).learn(10, callback=ArrivalCurriculumCallback())


@pytest.mark.parametrize("bad", [dict(curriculum_fraction=(0.6, 0.4)), dict(curriculum_timesteps=(-1, 5))])
def test_curriculum_rejects_bad_spans(bad):
    with pytest.raises(ValueError, match="must be"):
        ArrivalCurriculumCallback(**bad)
