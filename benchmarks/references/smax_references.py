"""
Scripted references for ``benchmarks.runners.smax``: what a learner's win rate on an SMAX map should be compared with.

- ``random``: uniform over the available actions;
- ``focus_fire``: every ally attacks the enemy in range with the least health, else moves toward the closest
  enemy it sees, else east (toward the enemy's half: the allies start in the west). No micro (no retreat of
  damaged units); it reads nothing but the ally's own observation.

Episode ``i`` of a reference is reset with ``EVAL_SEED_OFFSET + i``: the learners' seed-0 evaluation episodes.
"""

import numpy as np

EVAL_SEED_OFFSET = 10**6
MOVE_VECTORS = np.array([[0, 1], [1, 0], [0, -1], [-1, 0]])  # SMAX's movement actions 0-3 (north, east, south, west)
STOP, EAST, FIRST_ATTACK = 4, 1, 5
REFERENCES = ("random", "focus_fire")


def focus_fire_action(observation: np.ndarray, mask: np.ndarray, n_allies: int, n_enemies: int, n_features: int) -> int:
    """
    The ``focus_fire`` reference's action for one ally, from its own SMAX unit-list observation.

    :param observation: the ally's observation: ``n_allies - 1`` allies, then ``n_enemies`` enemies, ``n_features``
        each (health, relative x, relative y, ...), then its own features
    :param mask: the ally's available actions
    :return: an available action
    """
    enemies = observation[(n_allies - 1) * n_features :][: n_enemies * n_features].reshape(n_enemies, n_features)
    health, offsets = enemies[:, 0], enemies[:, 1:3]
    in_range = np.flatnonzero(mask[FIRST_ATTACK : FIRST_ATTACK + n_enemies])
    if len(in_range):
        return FIRST_ATTACK + int(in_range[np.argmin(health[in_range])])
    seen = np.flatnonzero(health > 0)
    move = EAST
    if len(seen):
        closest = seen[np.argmin(np.linalg.norm(offsets[seen], axis=1))]
        move = int(np.argmax(MOVE_VECTORS @ offsets[closest]))
    return move if mask[move] else STOP


def reference_win_rate(scenario: str, policy: str, n_episodes: int, seed: int = 0) -> float:
    """
    Win rate of a scripted reference (``"random"`` or ``"focus_fire"``) over ``n_episodes`` episodes.

    :param seed: the random reference's generator seed
    """
    from sb3_fdmarl.envs import make

    if policy not in REFERENCES:
        raise ValueError(f"unknown reference {policy!r}; allowed: {REFERENCES}")
    env, rng, wins = make(f"smax-{scenario}"), np.random.default_rng(seed), 0
    smax = env.core.env
    layout = (smax.num_allies, smax.num_enemies, len(smax.unit_features))
    for episode in range(n_episodes):
        observations, infos = env.reset(seed=EVAL_SEED_OFFSET + episode)
        while env.agents:
            actions = {}
            for agent in env.agents:
                mask = infos[agent]["action_mask"]
                if policy == "random" or not infos[agent]["alive"]:
                    actions[agent] = int(rng.choice(np.flatnonzero(mask)))
                else:
                    actions[agent] = focus_fire_action(observations[agent], mask, *layout)
            observations, _, _, _, infos = env.step(actions)
        wins += bool(infos[env.possible_agents[0]]["won"])
    return wins / n_episodes
