import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from sb3_fdmarl.envs import traffic_junction_v0
from sb3_fdmarl.envs.traffic_junction_v0 import BRAKE, GAS, LAYOUTS

DIFFICULTIES = ["easy", "medium", "hard"]


def run(env, policy):
    """Step ``env`` to the end of the episode with ``policy(t, env) -> actions``; return per-step records."""
    history = []
    while env.agents:
        obs, rewards, terms, truncs, infos = env.step(policy(env.t, env))
        history.append((obs, rewards, truncs, infos))
    return history


def cars_by_route(infos):
    return {info["route_id"]: agent for agent, info in infos.items() if info["alive"]}


@pytest.mark.parametrize("difficulty", DIFFICULTIES)
def test_parallel_api(difficulty):
    env = traffic_junction_v0.parallel_env(difficulty=difficulty, vision=1, p_arrive=(0.3, 0.3))
    parallel_api_test(env, num_cycles=LAYOUTS[difficulty].max_steps + 5)


@pytest.mark.parametrize("difficulty", DIFFICULTIES)
def test_seed_determinism(difficulty):
    parallel_seed_test(lambda: traffic_junction_v0.parallel_env(difficulty=difficulty, p_arrive=(0.5, 0.5)))
    env_a = traffic_junction_v0.parallel_env(difficulty=difficulty, p_arrive=(0.5, 0.5))
    env_b = traffic_junction_v0.parallel_env(difficulty=difficulty, p_arrive=(0.5, 0.5))
    env_a.reset(seed=3)
    env_b.reset(seed=3)
    gas = lambda t, env: dict.fromkeys(env.agents, GAS)  # noqa: E731
    routes_a = [cars_by_route(step[3]) for step in run(env_a, gas)]
    routes_b = [cars_by_route(step[3]) for step in run(env_b, gas)]
    assert routes_a == routes_b
    assert any(routes_a)


@pytest.mark.parametrize(
    "difficulty, n_routes, lengths",
    [("easy", 2, {7}), ("medium", 12, {13, 14, 15}), ("hard", 56, set(range(9, 28)))],
)
def test_route_counts_and_lengths(difficulty, n_routes, lengths):
    env = traffic_junction_v0.parallel_env(difficulty=difficulty)
    layout = LAYOUTS[difficulty]
    assert env.n_routes == n_routes
    assert np.bincount(env.route_entry).tolist() == [n_routes // len(layout.entries)] * len(layout.entries)
    route_lengths = {len(route) for route in env.routes}
    assert route_lengths <= lengths
    if difficulty == "hard":
        assert min(route_lengths) == 9 and max(route_lengths) == 27
    for route, entry in zip(env.routes, env.route_entry, strict=True):
        assert tuple(route[0]) == layout.entries[entry][0]
        assert np.all(np.abs(np.diff(route, axis=0)).sum(axis=1) == 1), "cells must be adjacent"
        assert len({tuple(cell) for cell in route}) == len(route), "no cell twice"
        assert env.road[route[:, 0], route[:, 1]].all()
        assert np.isin(route[-1], [0, layout.size - 1]).any(), "routes end on the border"
        assert tuple(route[-1]) not in {cell for cell, _ in layout.entries}, "routes exit on outgoing lanes"


def test_hard_straight_routes_are_18_cells():
    env = traffic_junction_v0.parallel_env(difficulty="hard")
    for entry, (_, heading) in enumerate(LAYOUTS["hard"].entries):
        fixed_axis = heading.index(0)  # a straight route keeps this coordinate
        routes = [route for route, e in zip(env.routes, env.route_entry, strict=True) if e == entry]
        straight = [route for route in routes if len(set(route[:, fixed_axis])) == 1]
        assert len(straight) == 1
        assert len(straight[0]) == 18


@pytest.mark.parametrize("difficulty", DIFFICULTIES)
def test_lanes_are_one_way(difficulty):
    """Right-hand traffic: outside junctions every road cell is driven in a single direction."""
    env = traffic_junction_v0.parallel_env(difficulty=difficulty)
    directions = {}
    junction = np.zeros_like(env.road)
    for top, left, side in LAYOUTS[difficulty].junction_blocks:
        junction[top : top + side, left : left + side] = True
    for route in env.routes:
        for cell, nxt in zip(route[:-1], route[1:], strict=True):
            if not junction[tuple(cell)]:
                directions.setdefault(tuple(cell), set()).add(tuple(nxt - cell))
    assert all(len(d) == 1 for d in directions.values())


@pytest.mark.parametrize("difficulty", DIFFICULTIES)
def test_lone_car_all_gas_reward(difficulty):
    """A car on a route of L cells leaves on its L-th gas action and collects -0.01 * L(L-1)/2."""
    env = traffic_junction_v0.parallel_env(difficulty=difficulty, p_arrive=(1.0, 1.0), max_steps=40)
    env.reset(seed=0)
    _, _, _, _, infos = env.step(dict.fromkeys(env.agents, BRAKE))
    env.unwrapped.set_arrival_rate(0.0)
    entry_cars = cars_by_route(infos)
    assert len(entry_cars) == len(LAYOUTS[difficulty].entries), "one arrival per entry"
    route_id, driver = next(iter(entry_cars.items()))
    length = len(env.routes[route_id])
    total, gas_actions = 0.0, 0
    while True:
        actions = {agent: GAS if agent == driver else BRAKE for agent in env.agents}
        _, rewards, _, _, infos = env.step(actions)
        gas_actions += 1
        total += rewards[driver]
        if not infos[driver]["alive"]:
            break
        assert gas_actions < length
        assert rewards[driver] == pytest.approx(-0.01 * gas_actions)
    assert gas_actions == length
    assert rewards[driver] == 0.0
    assert total == pytest.approx(-0.01 * length * (length - 1) / 2)
    assert infos[driver]["route_id"] == -1
    history = run(env, lambda t, e: dict.fromkeys(e.agents, BRAKE))
    assert history[-1][3][driver]["success"] == 1.0
    assert all(not info["collision"] for step in history for info in step[3].values())


def test_collision_penalty_every_overlapping_step():
    """easy: both entries are 3 cells from the one-cell junction; meeting there and braking keeps the overlap."""
    env = traffic_junction_v0.parallel_env(difficulty="easy", p_arrive=(1.0, 1.0))
    env.reset(seed=0)
    env.step(dict.fromkeys(env.agents, BRAKE))
    env.unwrapped.set_arrival_rate(0.0)
    cars = ["car_0", "car_1"]
    overlapping = []
    for t in range(6):
        action = GAS if t < 3 else BRAKE
        obs, rewards, _, _, infos = env.step(dict.fromkeys(env.agents, action))
        for car in cars:
            assert infos[car]["alive"]
            expected = -0.01 * (t + 1) + (-10.0 if t >= 2 else 0.0)
            assert rewards[car] == pytest.approx(expected)
            assert infos[car]["collision"] == (t >= 2)
            assert obs[car][-1] == (2.0 if t >= 2 else 1.0), "the car count of the shared cell"
        overlapping.append(infos["car_0"]["collision"])
    assert overlapping == [False, False, True, True, True, True]
    history = run(env, lambda t, e: dict.fromkeys(e.agents, GAS))
    final_infos = history[-1][3]
    assert {info["success"] for info in final_infos.values()} == {0.0}
    assert not any(info["is_success"] for info in final_infos.values())


def test_no_arrival_onto_occupied_entry():
    env = traffic_junction_v0.parallel_env(difficulty="easy", p_arrive=(1.0, 1.0))
    env.reset(seed=0)
    for _ in range(5):
        _, _, _, _, infos = env.step(dict.fromkeys(env.agents, BRAKE))
        assert sum(info["alive"] for info in infos.values()) == 2
        assert not any(info["collision"] for info in infos.values())


def test_slots_are_capped_and_recycled():
    env = traffic_junction_v0.parallel_env(difficulty="hard", p_arrive=(1.0, 1.0), max_steps=80)
    env.reset(seed=0)
    history = run(env, lambda t, e: dict.fromkeys(e.agents, GAS))
    alive_counts = [sum(info["alive"] for info in step[3].values()) for step in history]
    assert max(alive_counts) == 20
    route_changes = sum(
        prev[3]["car_0"]["route_id"] != cur[3]["car_0"]["route_id"] and cur[3]["car_0"]["alive"]
        for prev, cur in zip(history[:-1], history[1:], strict=True)
    )
    assert route_changes >= 2, "slot 0 is reused by later cars"


def test_dead_slots_zero_obs_zero_reward_actions_ignored():
    env = traffic_junction_v0.parallel_env(difficulty="medium", p_arrive=(0.0, 0.0))
    obs, infos = env.reset(seed=0)
    assert env.agents == env.possible_agents
    assert all(not np.any(o) for o in obs.values())
    assert all(not info["alive"] and info["route_id"] == -1 for info in infos.values())
    obs, rewards, terms, truncs, infos = env.step(dict.fromkeys(env.agents, GAS))
    assert all(not np.any(o) for o in obs.values())
    assert set(rewards.values()) == {0.0}
    assert not any(info["alive"] for info in infos.values())


def test_observation_layout():
    env = traffic_junction_v0.parallel_env(difficulty="easy", vision=1, p_arrive=(1.0, 1.0))
    space = env.observation_space("car_0")
    assert space.shape == (2 + 9 * (env.n_words + 1),)
    assert space.dtype == np.float32
    env.reset(seed=0)
    obs, _, _, _, infos = env.step(dict.fromkeys(env.agents, BRAKE))
    for agent, info in infos.items():
        assert space.contains(obs[agent])
        if not info["alive"]:
            continue
        cells = obs[agent][2:].reshape(9, env.n_words + 1)
        assert obs[agent][0] == 0.0
        assert obs[agent][1] == info["route_id"] / (env.n_routes - 1)
        assert np.all(cells[:, :-1].sum(axis=1) == 1), "one location word per window cell"
        assert cells[4, -1] == 1.0, "the car itself in the centre"
        route = env.routes[info["route_id"]]
        assert cells[4, :-1].argmax() == env.window_words[route[0][0] * env.size + route[0][1]][4]
    _, _, _, _, _ = env.step(dict.fromkeys(env.agents, BRAKE))
    obs, *_ = env.step({"car_0": GAS, "car_1": BRAKE})
    assert obs["car_0"][0] == GAS and obs["car_1"][0] == BRAKE


@pytest.mark.parametrize("difficulty", DIFFICULTIES)
def test_truncation_at_max_steps(difficulty):
    env = traffic_junction_v0.parallel_env(difficulty=difficulty)
    env.reset(seed=1)
    history = run(env, lambda t, e: {a: e.action_space(a).sample() for a in e.agents})
    assert len(history) == LAYOUTS[difficulty].max_steps
    assert all(history[-1][2].values()) and len(history[-1][2]) == LAYOUTS[difficulty].n_cars
    assert not any(any(step[2].values()) for step in history[:-1])
    assert env.agents == []
    assert all("success" in info for info in history[-1][3].values())
    assert not any("success" in info for step in history[:-1] for info in step[3].values())


def test_curriculum_setters():
    env = traffic_junction_v0.parallel_env(difficulty="easy")
    assert (env.p_start, env.p_end) == (0.1, 0.2) and env.arrival_rate == 0.1
    env.set_training_progress(0.5)
    assert env.arrival_rate == pytest.approx(0.15)
    env.set_training_progress(3.0)
    assert env.arrival_rate == pytest.approx(0.2)
    env.set_arrival_rate(0.7)
    assert env.arrival_rate == 0.7
    with pytest.raises(ValueError, match="1.5"):
        env.set_arrival_rate(1.5)

    env = traffic_junction_v0.parallel_env(difficulty="hard", curriculum_steps=(10, 50))
    env.reset(seed=0)
    assert env.arrival_rate == pytest.approx(0.03)
    for _ in range(30):
        if not env.agents:
            env.reset()
        env.step(dict.fromkeys(env.agents, GAS))
    env.reset()
    assert env.arrival_rate == pytest.approx(0.03 + 0.02 * 0.5)


def test_arrival_rate_drives_traffic():
    def arrivals(p):
        env = traffic_junction_v0.parallel_env(difficulty="medium", p_arrive=(p, p))
        env.reset(seed=0)
        history = run(env, lambda t, e: dict.fromkeys(e.agents, GAS))
        return sum(sum(info["alive"] for info in step[3].values()) for step in history)

    assert arrivals(0.0) == 0
    assert arrivals(0.05) < arrivals(0.3)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"difficulty": "extreme"}, "extreme"),
        ({"p_arrive": (0.2, 0.1)}, "start rate"),
        ({"p_arrive": (-0.1, 0.2)}, "-0.1"),
        ({"p_arrive": (0.1, 1.2)}, "1.2"),
        ({"vision": -1}, "vision=-1"),
        ({"max_steps": 0}, "max_steps"),
        ({"render_mode": "human"}, "human"),
        ({"curriculum_steps": (5, 2)}, "curriculum_steps"),
    ],
)
def test_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        traffic_junction_v0.parallel_env(**kwargs)


def test_render_modes():
    env = traffic_junction_v0.parallel_env(difficulty="easy", p_arrive=(1.0, 1.0), render_mode="rgb_array")
    env.reset(seed=0)
    env.step(dict.fromkeys(env.agents, BRAKE))
    for _ in range(3):
        env.step(dict.fromkeys(env.agents, GAS))
    image = env.render()
    px = env.cell_pixels
    assert image.shape == (7 * px, 7 * px, 3) and image.dtype == np.uint8
    junction_block = image[3 * px : 4 * px, 3 * px : 4 * px]
    assert tuple(junction_block[0, 0]) == (255, 0, 0), "collision highlighted"
    assert tuple(image[0, 0]) != tuple(junction_block[0, 0])

    env = traffic_junction_v0.parallel_env(difficulty="easy", p_arrive=(1.0, 1.0), render_mode="ansi")
    env.reset(seed=0)
    env.step(dict.fromkeys(env.agents, BRAKE))
    for _ in range(3):
        env.step(dict.fromkeys(env.agents, GAS))
    text = env.render()
    lines = text.splitlines()
    assert len(lines) == 8 and lines[0].startswith("t=4/20")
    assert lines[1 + 3][3] == "X"

    with pytest.warns(UserWarning, match="render_mode"):
        assert traffic_junction_v0.parallel_env().render() is None


def test_aec_env():
    aec = traffic_junction_v0.env(difficulty="medium")
    aec.reset(seed=0)
    assert aec.possible_agents == [f"car_{i}" for i in range(10)]


@pytest.mark.parametrize("difficulty", DIFFICULTIES)
def test_route_picks_draw_as_integers_does(difficulty):
    """The single-route shortcut of easy keeps the stream of ``integers``: seeds give the trajectories they gave."""
    env = traffic_junction_v0.parallel_env(difficulty=difficulty).unwrapped
    env.reset(seed=5)
    reference = np.random.default_rng(11)
    env.np_random = np.random.default_rng(11)
    for _ in range(50):
        np.testing.assert_array_equal(env._pick_routes(), reference.integers(env.entry_n_routes))
        assert env.np_random.random() == reference.random()
    assert env.single_route_entries == (difficulty == "easy")
