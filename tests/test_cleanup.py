import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from pettingzoo.test import parallel_api_test, parallel_seed_test
from stable_baselines3.common.policies import ActorCriticPolicy

from sb3_fdmarl.envs import cleanup_v0
from sb3_fdmarl.envs.cleanup_v0 import (
    AGENT_COLOURS,
    BACKWARD,
    CLEAN,
    COLOURS,
    DOWN,
    FINE,
    FORWARD,
    LEFT,
    RIGHT,
    STAY,
    STRAFE_LEFT,
    STRAFE_RIGHT,
    TURN_CCW,
    TURN_CW,
    UP,
)
from sb3_fdmarl.torch_layers import SmallCnnExtractor


def placed_env(positions, directions, seed=0, **kwargs):
    """A reset env whose agents stand at ``positions`` facing ``directions``."""
    env = cleanup_v0.parallel_env(n_agents=len(positions), **kwargs)
    env.reset(seed=seed)
    env.agent_pos = np.array(positions)
    env.agent_dir = np.array(directions)
    return env


def act(env, *actions):
    return env.step(dict(zip(env.possible_agents, actions, strict=True)))


def test_map_and_spaces():
    env = cleanup_v0.parallel_env()
    assert (env.height, env.width) == (25, 18)
    assert env.n_river_cells == 119 and env.initial_waste.sum() == 56 and len(env.spawn_cells) == 10
    obs, infos = env.reset(seed=0)
    assert env.waste_density == pytest.approx(56 / 119)
    assert env.agents == [f"agent_{i}" for i in range(5)]
    space = env.observation_space("agent_0")
    assert space == spaces.Box(0, 255, (15, 15, 3), np.uint8)
    assert env.action_space("agent_0") == spaces.Discrete(9)
    assert all(space.contains(o) for o in obs.values())
    assert len({tuple(p) for p in env.agent_pos}) == 5
    assert infos["agent_0"]["waste_density"] == pytest.approx(56 / 119)


@pytest.mark.parametrize("n_agents", [2, 5, 9])
def test_parallel_api(n_agents):
    parallel_api_test(cleanup_v0.parallel_env(n_agents=n_agents), num_cycles=60)


def test_seed_determinism():
    parallel_seed_test(lambda: cleanup_v0.parallel_env())
    trajectories = []
    for _ in range(2):
        env = cleanup_v0.parallel_env(max_cycles=100)
        env.reset(seed=7)
        rng = np.random.default_rng(1)
        positions = []
        while env.agents:
            env.step({agent: int(rng.integers(9)) for agent in env.agents})
            positions.append(env.agent_pos.copy())
        trajectories.append((np.array(positions), env.waste.copy()))
    np.testing.assert_array_equal(trajectories[0][0], trajectories[1][0])
    np.testing.assert_array_equal(trajectories[0][1], trajectories[1][1])


def test_no_apple_while_waste_density_at_least_threshold():
    env = cleanup_v0.parallel_env(max_cycles=300)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    while env.agents:
        _, rewards, _, _, infos = env.step({agent: int(rng.integers(8)) for agent in env.agents})
        assert not env.apples.any()
        assert max(rewards.values()) <= 0
        assert infos["agent_0"]["waste_density"] == pytest.approx(56 / 119)

    env = cleanup_v0.parallel_env(max_cycles=100)
    env.reset(seed=0)
    env.waste[tuple(np.argwhere(env.waste)[48:].T)] = False  # 48 waste cells: d = 0.403
    while env.agents:
        env.step(dict.fromkeys(env.agents, STAY))
        assert not env.apples.any() and env.waste.sum() == 48


def test_clean_beam_turns_first_waste_of_each_lane():
    env = placed_env([(8, 7), (1, 8)], [LEFT, UP])  # on the stream, facing the waste rows 8 and 9
    _, rewards, _, _, infos = act(env, CLEAN, STAY)
    assert infos["agent_0"]["cleaned"] == 2 and infos["agent_1"]["cleaned"] == 0
    assert not env.waste[8, 6] and not env.waste[9, 6] and env.waste[8, 5] and env.waste[9, 5]
    assert env.waste_density == pytest.approx(54 / 119)
    assert rewards == {"agent_0": 0.0, "agent_1": 0.0}
    act(env, CLEAN, STAY)
    assert not env.waste[8, 5] and not env.waste[9, 5] and env.waste[8, 4]
    assert env.waste.sum() == 52


def test_cleaning_enough_waste_makes_apples_grow():
    shooters = [(2, 7), (6, 6), (8, 7), (11, 6), (13, 7), (15, 5), (17, 6), (19, 5), (21, 6)]
    env = placed_env(shooters, [LEFT] * 9, max_cycles=60)
    densities, apples_seen = [], 0
    for t in range(60):
        _, rewards, _, _, infos = act(env, *([CLEAN if t < 6 else STAY] * 9))
        if t == 0:
            assert all(infos[agent]["cleaned"] >= 1 for agent in env.possible_agents)
        densities.append(infos["agent_0"]["waste_density"])
        apples_seen += int(env.apples.sum())
        assert not env.apples[env.agent_pos[:, 0], env.agent_pos[:, 1]].any()
        assert np.all(env.apple_cells[env.apples])
    assert min(densities) < 0.2
    assert apples_seen > 0


def test_fine_costs_shooter_and_hit_agents():
    # agent_0 at (4, 2) faces east; agent_1 in its front lane shields agent_2; agent_3 beside it in a side lane
    env = placed_env([(4, 2), (4, 5), (4, 6), (5, 2)], [RIGHT, UP, UP, UP])
    _, rewards, _, _, infos = act(env, FINE, STAY, STAY, STAY)
    assert rewards == {"agent_0": -1.0, "agent_1": -50.0, "agent_2": 0.0, "agent_3": -50.0}
    assert infos["agent_0"]["fines_given"] == 2
    assert [infos[a]["fines_received"] for a in env.possible_agents] == [0, 1, 0, 1]
    _, rewards, _, _, _ = act(env, STAY, FINE, STAY, STAY)  # agent_2 stands beside agent_1, in its side lane
    assert rewards == {"agent_0": 0.0, "agent_1": -1.0, "agent_2": -50.0, "agent_3": 0.0}


def test_beam_reach_front_lane_one_cell_longer():
    # front lane of (4, 2) facing east covers columns 3..7, side lanes columns 2..6
    env = placed_env([(4, 2), (4, 7), (3, 6)], [RIGHT, UP, UP])
    _, rewards, *_ = act(env, FINE, STAY, STAY)
    assert rewards["agent_1"] == -50.0 and rewards["agent_2"] == -50.0
    env = placed_env([(4, 2), (4, 8), (3, 7)], [RIGHT, UP, UP])
    _, rewards, *_ = act(env, FINE, STAY, STAY)
    assert rewards == {"agent_0": -1.0, "agent_1": 0.0, "agent_2": 0.0}


def test_moves_are_relative_to_orientation_and_walls_block():
    env = placed_env([(4, 7), (20, 8)], [RIGHT, UP])
    for action, expected in [(FORWARD, (4, 8)), (STRAFE_LEFT, (3, 8)), (BACKWARD, (3, 7)), (STRAFE_RIGHT, (4, 7))]:
        act(env, action, STAY)
        assert tuple(env.agent_pos[0]) == expected
    act(env, TURN_CW, TURN_CCW)
    assert env.agent_dir.tolist() == [DOWN, LEFT]
    env = placed_env([(1, 1), (20, 8)], [UP, UP])
    act(env, FORWARD, STAY)
    act(env, STRAFE_LEFT, STAY)
    assert tuple(env.agent_pos[0]) == (1, 1)


@pytest.mark.parametrize(
    "positions, directions, actions, expected",
    [
        ([(4, 6), (4, 7)], [RIGHT, LEFT], [FORWARD, FORWARD], [(4, 6), (4, 7)]),  # no swaps
        ([(4, 6), (4, 7)], [RIGHT, RIGHT], [FORWARD, FORWARD], [(4, 7), (4, 8)]),  # chain
        ([(4, 6), (4, 7)], [RIGHT, RIGHT], [FORWARD, STAY], [(4, 6), (4, 7)]),  # into a stayer
        ([(4, 6), (4, 7)], [RIGHT, RIGHT], [FORWARD, TURN_CW], [(4, 6), (4, 7)]),  # into a turning agent
        ([(4, 6), (4, 7), (5, 7), (5, 6)], [RIGHT, DOWN, LEFT, UP], [FORWARD] * 4, [(4, 7), (5, 7), (5, 6), (4, 6)]),
    ],
)
def test_move_conflicts(positions, directions, actions, expected):
    env = placed_env(positions, directions)
    act(env, *actions)
    assert [tuple(p) for p in env.agent_pos] == expected


def test_contested_cell_goes_to_a_random_one():
    winners = set()
    for seed in range(20):
        env = placed_env([(4, 6), (4, 8)], [RIGHT, LEFT], seed=seed)
        act(env, FORWARD, FORWARD)
        moved = [tuple(p) == (4, 7) for p in env.agent_pos]
        assert sum(moved) == 1
        winners.add(moved.index(True))
    assert winners == {0, 1}


def test_agents_never_share_a_cell():
    env = cleanup_v0.parallel_env(n_agents=9, max_cycles=400)
    env.reset(seed=2)
    rng = np.random.default_rng(2)
    while env.agents:
        env.step({agent: int(rng.choice([STRAFE_LEFT, STRAFE_RIGHT, FORWARD, BACKWARD, TURN_CW])) for agent in env.agents})
        assert len({tuple(p) for p in env.agent_pos}) == 9
        assert not env.wall[env.agent_pos[:, 0], env.agent_pos[:, 1]].any()


def test_eating_an_apple():
    env = placed_env([(4, 12), (20, 8)], [RIGHT, UP])
    env.apples[4, 13] = True
    _, rewards, _, _, infos = act(env, FORWARD, STAY)
    assert rewards["agent_0"] == 1.0 and infos["agent_0"]["apples"] == 1
    assert not env.apples[4, 13]


@pytest.mark.parametrize("position, direction", [((1, 9), UP), ((4, 16), RIGHT), ((23, 8), DOWN), ((4, 1), LEFT)])
def test_view_rotation(position, direction):
    wall = COLOURS["wall"]
    env = placed_env([position, (12, 9)], [direction, UP])
    obs, *_ = act(env, STAY, STAY)
    view = obs["agent_0"]
    assert tuple(view[7, 7]) == tuple(AGENT_COLOURS[0])
    assert tuple(view[6, 7]) == wall, "the wall in front is drawn above the agent"
    assert tuple(view[8, 7]) != wall

    env = placed_env([position, (12, 9)], [direction, UP], fixed_view_rotation=False)
    obs, *_ = act(env, STAY, STAY)
    quirk_row = 8 if direction in (LEFT, RIGHT) else 6
    assert tuple(obs["agent_0"][quirk_row, 7]) == wall, "reference quirk: LEFT/RIGHT views upside down"


def test_fixed_view_keeps_left_on_the_left():
    env = placed_env([(1, 9), (12, 9)], [RIGHT, UP])  # facing east, the wall of row 0 is on the agent's left
    obs, *_ = act(env, STAY, STAY)
    assert tuple(obs["agent_0"][7, 6]) == COLOURS["wall"]
    assert tuple(obs["agent_0"][7, 8]) != COLOURS["wall"]


@pytest.mark.parametrize("beams_visible", [True, False])
def test_beam_visibility_flag(beams_visible):
    env = placed_env([(4, 7), (20, 8)], [RIGHT, UP], beams_visible=beams_visible)
    obs, *_ = act(env, FINE, STAY)
    assert (tuple(obs["agent_0"][6, 7]) == COLOURS["fine"]) == beams_visible
    obs, *_ = act(env, CLEAN, STAY)
    assert (tuple(obs["agent_0"][5, 7]) == COLOURS["clean"]) == beams_visible
    obs, *_ = act(env, STAY, STAY)
    assert tuple(obs["agent_0"][6, 7]) == COLOURS["floor"], "beams last one step"


def test_collective_return_in_final_infos():
    env = cleanup_v0.parallel_env(max_cycles=40)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    total = 0.0
    while env.agents:
        _, rewards, _, truncations, infos = env.step({agent: int(rng.integers(9)) for agent in env.agents})
        total += sum(rewards.values())
        assert ("collective_return" in infos["agent_0"]) == all(truncations.values())
    assert all(truncations.values()) and env.t == 40
    assert infos["agent_3"]["collective_return"] == pytest.approx(total)
    assert total < 0, "random agents fine each other"


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"n_agents": 1}, "n_agents=1"),
        ({"n_agents": 10}, "2 to 9"),
        ({"max_cycles": 0}, "max_cycles"),
        ({"render_mode": "human"}, "human"),
    ],
)
def test_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        cleanup_v0.parallel_env(**kwargs)


def test_render():
    env = cleanup_v0.parallel_env(render_mode="rgb_array")
    env.reset(seed=0)
    env.step({agent: FINE for agent in env.agents})
    image = env.render()
    px = env.cell_pixels
    assert image.shape == (25 * px, 18 * px, 3) and image.dtype == np.uint8
    assert tuple(image[0, 0]) == COLOURS["wall"]
    assert (image == np.array(COLOURS["fine"], dtype=np.uint8)).all(axis=2).any()
    with pytest.warns(UserWarning, match="render_mode"):
        assert cleanup_v0.parallel_env().render() is None
    aec = cleanup_v0.env(n_agents=2)
    aec.reset(seed=0)
    assert aec.possible_agents == ["agent_0", "agent_1"]


def image_dict_space(inbox_dim=4):
    return spaces.Dict(
        {"obs": spaces.Box(0, 255, (15, 15, 3), np.uint8), "inbox": spaces.Box(-1.0, 1.0, (inbox_dim,), np.float32)}
    )


def test_small_cnn_extractor_dict_space():
    space = image_dict_space()
    extractor = SmallCnnExtractor(space)
    assert extractor.features_dim == 32
    conv = extractor.cnn[0]
    assert (conv.in_channels, conv.out_channels, conv.kernel_size) == (3, 6, (3, 3))
    assert extractor.mlp[0].in_features == 6 * 13 * 13 + 4
    batch = {key: th.as_tensor(np.stack([space[key].sample() for _ in range(5)])) for key in space}
    features = extractor(batch)
    assert features.shape == (5, 32)
    scaled = extractor({"obs": batch["obs"].float() / 255.0, "inbox": batch["inbox"]})
    th.testing.assert_close(features, scaled)
    moved = extractor({"obs": batch["obs"], "inbox": batch["inbox"] + 1.0})
    assert not th.allclose(features, moved), "the inbox reaches the features"


def test_small_cnn_extractor_plain_and_channels_first_images():
    hwc = spaces.Box(0, 255, (15, 15, 3), np.uint8)
    chw = spaces.Box(0, 255, (3, 15, 15), np.uint8)
    image = th.as_tensor(hwc.sample()[None])
    ext_hwc, ext_chw = SmallCnnExtractor(hwc), SmallCnnExtractor(chw)
    ext_chw.load_state_dict(ext_hwc.state_dict())
    th.testing.assert_close(ext_hwc(image), ext_chw(image.permute(0, 3, 1, 2)))
    with pytest.raises(ValueError, match="image key"):
        SmallCnnExtractor(spaces.Dict({"inbox": spaces.Box(-1, 1, (3,))}))


def test_small_cnn_extractor_in_sb3_policy():
    space = image_dict_space()
    policy = ActorCriticPolicy(
        space, spaces.Discrete(9), lambda _: 1e-3, features_extractor_class=SmallCnnExtractor, net_arch=[]
    )
    env = cleanup_v0.parallel_env()
    obs, _ = env.reset(seed=0)
    observation = {"obs": obs["agent_0"][None], "inbox": np.zeros((1, 4), dtype=np.float32)}
    actions, _ = policy.predict(observation)
    assert actions.shape == (1,) and 0 <= actions[0] < 9
    features = policy.extract_features(policy.obs_to_tensor(observation)[0], policy.features_extractor)
    direct = policy.features_extractor({"obs": th.as_tensor(observation["obs"]), "inbox": th.zeros(1, 4)})
    th.testing.assert_close(features, direct)
