"""SMAX (JaxMARL's SMAC rewrite) through smax_v0, and invalid-action masking in the agents."""

import subprocess
import sys

import numpy as np
import pytest
import torch as th

jax = pytest.importorskip("jax", reason="the smax extra is not installed: pip install 'sb3_fdmarl[smax]'")
from jaxmarl import make as make_jaxmarl  # noqa: E402
from jaxmarl.environments.smax import map_name_to_scenario  # noqa: E402
from pettingzoo.test import parallel_api_test, parallel_seed_test  # noqa: E402

from sb3_fdmarl import FDMARL, evaluate_team  # noqa: E402
from sb3_fdmarl.agent_inputs import ACTION_MASK_KEY  # noqa: E402
from sb3_fdmarl.envs import make, smax_v0  # noqa: E402
from sb3_fdmarl.envs.batched import ParallelEnvCopies, batched_env  # noqa: E402

ENV_ID = "smax-3m"


def env_fn():
    return make(ENV_ID)


def _random_available(rng: np.random.Generator, masks: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    return {agent: np.array([rng.choice(np.flatnonzero(row)) for row in mask]) for agent, mask in masks.items()}


@pytest.fixture(scope="module")
def team() -> FDMARL:
    team = FDMARL("MlpCommPolicy", env_fn, n_envs=8, comm_dim=2, seed=0, agent_kwargs=dict(n_steps=16))
    team.learn(8 * 16 * 4)
    return team


def test_pettingzoo_api_and_seeding():
    parallel_api_test(env_fn(), num_cycles=200)
    parallel_seed_test(env_fn)


def test_registry_has_the_papers_maps_but_2c_vs_64zg():
    for scenario, n_allies in (("3m", 3), ("2s3z", 5), ("5m_vs_6m", 5), ("3s5z_vs_3s6z", 8)):
        assert len(make(f"smax-{scenario}").possible_agents) == n_allies
    with pytest.raises(ValueError, match="'2c_vs_64zg' has no SMAX counterpart"):
        make(ENV_ID, scenario="2c_vs_64zg")


@pytest.mark.parametrize("dead_allies_stay, walls_cause_death", [(True, True), (False, True), (True, False)])
def test_trajectory_equals_jaxmarls_own_stepping(dead_allies_stay, walls_cause_death):
    env = make(ENV_ID, dead_allies_stay=dead_allies_stay, walls_cause_death=walls_cause_death)
    reference = make_jaxmarl("HeuristicEnemySMAX", scenario=map_name_to_scenario("3m"), walls_cause_death=walls_cause_death)
    key = jax.random.PRNGKey(11)
    key, reset_key = jax.random.split(key)
    ref_obs, ref_state = reference.reset(reset_key)
    observations, infos = env.reset(seed=11)
    rng = np.random.default_rng(0)
    for step in range(60):
        alive = np.asarray(ref_state.state.unit_alive[:3])
        for i, agent in enumerate(env.possible_agents):
            np.testing.assert_allclose(observations[agent], np.asarray(ref_obs[agent]) * alive[i], err_msg=f"step {step}")
        avail = reference.get_avail_actions(ref_state)
        for agent in env.possible_agents:
            np.testing.assert_array_equal(infos[agent]["action_mask"], np.asarray(avail[agent]))
        actions = {agent: int(rng.choice(np.flatnonzero(infos[agent]["action_mask"]))) for agent in env.agents}
        key, step_key = jax.random.split(key)
        ref_obs, ref_state, ref_rewards, ref_dones, _ = reference.step_env(
            step_key, ref_state, {agent: jax.numpy.int32(action) for agent, action in actions.items()}
        )
        observations, rewards, terminations, truncations, infos = env.step(actions)
        for i, agent in enumerate(env.possible_agents):
            # JaxMARL rewards the dead allies too; without dead_allies_stay their slot ends with reward 0.
            assert rewards[agent] == pytest.approx(float(ref_rewards[agent]) * (alive[i] or dead_allies_stay))
            assert infos[agent]["unit_alive"] == bool(ref_state.state.unit_alive[i])
            assert infos[agent]["alive"] == (dead_allies_stay or bool(ref_state.state.unit_alive[i]))
        if bool(ref_dones["__all__"]):
            assert not env.agents and all(terminations.values()) or all(truncations.values())
            break


@pytest.mark.parametrize("settings", [{}, {"dead_allies_stay": False}, {"timeout_terminates": True}])
def test_batched_stepping_equals_the_per_copy_loop(settings):
    n_envs = 4
    loop = ParallelEnvCopies([make(ENV_ID, max_steps=12, **settings) for _ in range(n_envs)])
    native = batched_env([make(ENV_ID, max_steps=12, **settings) for _ in range(n_envs)])
    assert type(native).__name__ == "SmaxBatched"
    first, second = loop.reset(seed=5), native.reset(seed=5)
    masks, rng, ended_per_step = first.action_masks, np.random.default_rng(1), []
    for field in first._fields:
        _assert_same(getattr(first, field), getattr(second, field), field)
    west = 3
    for _ in range(300):
        actions = _random_available(rng, masks)
        for agent, mask in masks.items():  # copy 0's allies walk into the west edge: its battles end early, alone
            actions[agent][0] = west if mask[0, west] else actions[agent][0]
        expected, got = loop.step(actions), native.step(actions)
        for field in expected._fields:
            _assert_same(getattr(expected, field), getattr(got, field), field)
        masks = expected.action_masks
        ended_per_step.append(int(expected.episode_ended.sum()))
    # auto-resets happened both ways: of the ended copies alone, and of all copies when more ended at once
    slots = smax_v0.reset_slots(n_envs)
    assert any(0 < ended <= slots for ended in ended_per_step) and any(ended > slots for ended in ended_per_step)


@pytest.mark.parametrize("walls_cause_death", [True, False])
def test_walking_into_the_west_edge_kills_only_under_smaxs_wall_rule(walls_cause_death):
    env = make(ENV_ID, walls_cause_death=walls_cause_death)
    _, infos = env.reset(seed=3)
    west, stop, walker = 3, 4, env.possible_agents[0]
    for _ in range(8):  # a marine starts about 9 units from the west edge and walks about 1.6 per step
        actions = {agent: stop for agent in env.agents}
        actions[walker] = west if infos[walker]["action_mask"][west] else stop
        _, _, _, _, infos = env.step(actions)
    assert float(env._state.state.unit_positions[0, 0]) == 0.0
    assert infos[walker]["unit_alive"] == (not walls_cause_death)


@pytest.mark.parametrize("timeout_terminates", [False, True])
def test_the_time_limit_is_a_truncation_unless_timeout_terminates(timeout_terminates):
    env = make(ENV_ID, max_steps=3, timeout_terminates=timeout_terminates)
    env.reset(seed=0)
    for _ in range(3):
        _, _, terminations, truncations, infos = env.step(dict.fromkeys(env.agents, 4))  # everyone stops
    assert not env.agents and not infos[env.possible_agents[0]]["won"]
    assert all(terminations.values()) == timeout_terminates and all(truncations.values()) != timeout_terminates


def test_batched_copies_must_share_their_settings():
    match = "must share one scenario, max_steps, dead_allies_stay, walls_cause_death and timeout_terminates"
    with pytest.raises(ValueError, match=match):
        batched_env([env_fn(), make(ENV_ID, dead_allies_stay=False)])
    with pytest.raises(ValueError, match=match):
        batched_env([env_fn(), make(ENV_ID, walls_cause_death=False)])
    with pytest.raises(ValueError, match=match):
        batched_env([env_fn(), make(ENV_ID, timeout_terminates=True)])
    with pytest.raises(ValueError, match="dead_allies_stay=1 must be bool"):
        make(ENV_ID, dead_allies_stay=1)
    with pytest.raises(ValueError, match="dead_allies_stay must be True or False, got 1"):
        smax_v0.parallel_env(dead_allies_stay=1)


def _assert_same(expected, got, field):
    if isinstance(expected, dict):
        assert expected.keys() == got.keys(), field
        for key in expected:
            np.testing.assert_array_equal(expected[key], got[key], err_msg=f"{field}[{key}]")
    else:
        np.testing.assert_array_equal(expected, got, err_msg=field)


def test_masked_agents_are_stacked(team):
    # Stacked vs loop on masked agents (decisions, log-probs, three updates): tests/test_stacked_engine.py.
    assert team.masked_actions == dict.fromkeys(team.possible_agents, 8)
    assert sorted(team.engine.stacked_agents) == sorted(team.possible_agents)
    assert all(agent.policy.has_action_mask for agent in team.agents.values())


def test_stacked_sampling_respects_random_masks(team):
    (_, group), n = team.engine.groups[0], 4096
    rng = np.random.default_rng(1)
    masks = rng.random((group.n_agents, n, 8)) < 0.3
    masks[np.arange(group.n_agents)[:, None], np.arange(n), rng.integers(0, 8, (group.n_agents, n))] = True
    masks[:, :64] = False
    masks[:, :64, 7] = True  # only the last action: the inverse-CDF draw's edge
    x = th.as_tensor(rng.uniform(-1, 1, (group.n_agents, n, 79)).astype(np.float32))
    team.engine.start_rollout()
    for deterministic in (False, True):
        actions = group.decide(x, deterministic, th.as_tensor(masks)).actions.numpy()
        assert np.take_along_axis(masks, actions[..., None], -1).all()
        assert (actions[:, :64] == 7).all()


@pytest.mark.parametrize("uniform", [0.0, 1.0 - 2.0**-24], ids=["lowest", "highest"])
def test_stacked_sampling_never_picks_a_masked_action_at_the_edges_of_the_draw(team, monkeypatch, uniform):
    (_, group), n = team.engine.groups[0], 512
    masks = np.ones((group.n_agents, n, 8), dtype=bool)
    masks[:, : n // 2, 0] = False  # the first action masked: what a draw of 0 would pick
    masks[:, n // 2 :, 7] = False  # the last action masked: what a draw above the rounded total would pick
    x = th.as_tensor(np.random.default_rng(2).uniform(-1, 1, (group.n_agents, n, 79)).astype(np.float32))
    monkeypatch.setattr(th, "rand", lambda *shape, **kwargs: th.full(shape, uniform))
    team.engine.start_rollout()
    actions = group.decide(x, False, th.as_tensor(masks)).actions.numpy()
    assert np.take_along_axis(masks, actions[..., None], -1).all()


def test_rollouts_take_only_available_actions_and_keep_dead_allies_in_the_team(team):
    dead_steps = 0
    for _ in range(3):
        team.learn(8 * 16, reset_num_timesteps=False)
        for agent in team.agents.values():
            buffer = agent.rollout_buffer
            masks = buffer.observations[ACTION_MASK_KEY].reshape(-1, 8)
            actions = buffer.actions.reshape(-1).astype(int)
            assert (masks[np.arange(len(actions)), actions] > 0).all()
            assert (buffer.active > 0).all()  # dead allies stay in the updates (dead_allies_stay)
            dead = np.abs(buffer.observations["obs"].reshape(len(actions), -1)).sum(axis=1) == 0
            assert (actions[dead] == 4).all() and (masks[dead].sum(axis=1) == 1).all()  # a dead ally can only stop
            dead_steps += int(dead.sum())
    assert dead_steps > 0


def test_without_dead_allies_stay_dead_allies_are_skipped():
    team = FDMARL(
        "MlpCommPolicy",
        lambda: make(ENV_ID, dead_allies_stay=False),
        n_envs=8,
        comm_dim=2,
        seed=0,
        agent_kwargs=dict(n_steps=16),
    )
    dead_steps = 0
    for _ in range(3):
        team.learn(8 * 16, reset_num_timesteps=False)
        for agent in team.agents.values():
            buffer = agent.rollout_buffer
            active = buffer.active.reshape(-1) > 0
            observed = np.abs(buffer.observations["obs"].reshape(len(active), -1)).sum(axis=1) > 0
            assert (observed[active]).all()  # an active step is an alive ally (dead ones see zeros)
            dead_steps += int((~active).sum())
    assert dead_steps > 0  # allies died and their steps are masked out of the updates


def test_sampled_and_deterministic_actions_respect_random_masks(team):
    policy = team.agents["ally_0"].policy
    rng = np.random.default_rng(0)
    n = 4096
    masks = (rng.random((n, 8)) < 0.4).astype(np.float32)
    masks[np.arange(n), rng.integers(0, 8, n)] = 1.0
    inputs = {
        "obs": th.as_tensor(rng.uniform(-1, 1, (n, 75)).astype(np.float32)),
        "inbox": th.as_tensor(rng.uniform(-1, 1, (n, 4)).astype(np.float32)),
        ACTION_MASK_KEY: th.as_tensor(masks),
    }
    with th.no_grad():
        for deterministic in (False, True):
            actions = policy.forward_with_messages(inputs, deterministic=deterministic)[0].numpy().astype(int)
            assert (masks[np.arange(n), actions] > 0).all()


def test_masked_log_probs_and_entropy_match_the_masked_categorical(team):
    policy = team.agents["ally_1"].policy
    rng = np.random.default_rng(3)
    n = 64
    masks = (rng.random((n, 8)) < 0.5).astype(np.float32)
    masks[:, 4] = 1.0
    inputs = {
        "obs": th.as_tensor(rng.uniform(-1, 1, (n, 75)).astype(np.float32)),
        "inbox": th.as_tensor(rng.uniform(-1, 1, (n, 4)).astype(np.float32)),
        ACTION_MASK_KEY: th.as_tensor(masks),
    }
    actions = th.full((n,), 4)
    with th.no_grad():
        _, log_prob, entropy, *_ = policy.evaluate_actions_and_messages(inputs, actions, th.zeros(n, 2))
        latent_pi, _ = policy._latents(inputs)
        logits = policy.action_net(latent_pi).masked_fill(th.as_tensor(masks) == 0, -th.inf)
        log_probs = th.log_softmax(logits, dim=1)
        probabilities = log_probs.exp()
        expected_entropy = -(probabilities * log_probs.nan_to_num(neginf=0.0)).sum(dim=1)
    th.testing.assert_close(log_prob, log_probs[:, 4])
    th.testing.assert_close(entropy, expected_entropy)


def test_predict_and_evaluation_use_the_masks(team):
    env = env_fn()
    observations, infos = env.reset(seed=0)
    masks = {agent: info["action_mask"] for agent, info in infos.items()}
    with pytest.raises(ValueError, match=r"act with action masks: pass action_masks="):
        team.predict(observations)
    with pytest.raises(ValueError, match="allows no action"):
        team.predict(observations, action_masks={**masks, "ally_0": np.zeros(8)})
    only_stop = {agent: np.eye(8, dtype=np.int8)[4] for agent in masks}
    for deterministic in (False, True):
        actions, _ = team.predict(observations, action_masks=only_stop, deterministic=deterministic)
        assert set(actions.values()) == {4}
    result = evaluate_team(team, env_fn, n_episodes=2, seed=0)
    assert 0.0 <= result["metrics"]["success"]["mean"] <= 1.0  # SMAX's won flag, as the win rate


def test_evaluation_on_several_copies_uses_the_masks_and_equals_one_copy(team):
    environments = [env_fn() for _ in range(3)]
    observations = [env.reset(seed=seed)[0] for seed, env in enumerate(environments)]
    only_stop = [{agent: np.eye(8, dtype=np.int8)[4] for agent in copy} for copy in observations]
    for deterministic in (False, True):
        actions, _ = team.predict_batch(observations, [None] * 3, deterministic=deterministic, action_masks=only_stop)
        assert [set(copy.values()) for copy in actions] == [{4}] * 3
    with pytest.raises(ValueError, match=r"act with action masks: pass action_masks="):
        team.predict_batch(observations, [None] * 3)
    one = evaluate_team(team, env_fn, n_episodes=4, seed=0)
    several = evaluate_team(team, env_fn, n_episodes=4, seed=0, n_envs=3)
    assert [(e["return"], e["length"], e["metrics"]) for e in several["episodes"]] == [
        (e["return"], e["length"], e["metrics"]) for e in one["episodes"]
    ]


def test_windowed_lstm_agents_act_on_the_latest_mask():
    team = FDMARL("LstmCommPolicy", env_fn, n_envs=4, comm_dim=2, seed=0, agent_kwargs=dict(n_steps=8))
    assert team.engine.stacked_agents == []  # LstmCommPolicy runs on the loop engine
    space = team.agents["ally_0"].observation_space
    assert space[ACTION_MASK_KEY].shape == (8,) and space["obs"].shape == (4, 75)
    team.learn(4 * 8 * 6)
    for agent in team.agents.values():
        buffer = agent.rollout_buffer
        masks = buffer.observations[ACTION_MASK_KEY].reshape(-1, 8)
        actions = buffer.actions.reshape(-1).astype(int)
        assert (masks[np.arange(len(actions)), actions] > 0).all()
    env = env_fn()
    observations, _ = env.reset(seed=0)
    only_stop = {agent: np.eye(8, dtype=np.int8)[4] for agent in observations}
    for deterministic in (False, True):
        actions, _ = team.predict(observations, action_masks=only_stop, deterministic=deterministic, episode_start=True)
        assert set(actions.values()) == {4}
    result = evaluate_team(team, env_fn, n_episodes=2, seed=0)
    assert 0.0 <= result["metrics"]["success"]["mean"] <= 1.0


def test_missing_jaxmarl_is_a_one_line_error_with_the_install_command():
    code = (
        "import sys; sys.modules['jaxmarl'] = None\n"
        "from sb3_fdmarl.envs import make\n"
        "try:\n    make('smax-3m')\nexcept ImportError as error:\n    print(error)"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    message = result.stdout.strip()
    assert len(message.splitlines()) == 1 and 'pip install "sb3_fdmarl[smax]"' in message, result
