"""
What a team does in SMAX battles, beside the scripted references (issue 9): how its episodes end, how its allies die,
and how it fires.

    python -m benchmarks.runners.smax --scenarios 3m --methods ia2c --seeds 0 --timesteps 2000000 --save-dir runs/smax
    python -m benchmarks.runners.smax_diagnosis runs/smax/3m_ia2c_seed0 --scenario 3m --episodes 100

Per policy (the saved team, deterministic unless ``--sampled``, and the references ``focus_fire`` and ``random`` of
``benchmarks.references.smax_references``) over the same episodes (episode ``i`` reset with ``EVAL_SEED_OFFSET + i``,
the seed-0 evaluation episodes of ``smax.py``):

- ``won`` / ``lost`` (every ally dead) / ``timed_out`` shares, mean episode length;
- ``timed_out_out_of_sight``: share of episodes that time out with every living enemy beyond every living ally's
  sight range (a stand-off: the heuristic enemy, seeing no one, waits at its target point);
- ``ally_deaths_by_walls`` / ``ally_deaths_in_combat`` per episode (SMAX kills a unit that touches the map's edge:
  a death at the edge counts as by walls), ``enemies_killed`` per episode;
- ``fires_when_able``: share of alive-ally steps with an enemy in range where the ally attacks;
- ``same_target``: share of steps with two or more attacking allies where they all attack one enemy;
- ``weakest_target``: share of attacks aimed at the enemy in range with the least health (ties count).

``--env-kwargs k:v ...`` plays every policy on ``smax_v0`` with those options (e.g. ``walls_cause_death:false`` for a
team trained with it; ``ally_deaths_by_walls`` then counts combat deaths at the edge). The JSON (``--out``, default
``benchmarks/results/smax_diagnosis.json``) holds the measures of each policy.
"""

import argparse
import json
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.common import RESULTS_DIR, provenance
from benchmarks.references.smax_references import EVAL_SEED_OFFSET, FIRST_ATTACK, focus_fire_action
from zoo.utils import StoreDict

DEFAULT_OUTPUT = RESULTS_DIR / "smax_diagnosis.json"
Policy = Callable[[dict[str, np.ndarray], dict[str, np.ndarray], bool], dict[str, int]]
"""``(observations, action masks, episode start) -> actions`` of the alive allies."""


def unit_state(env: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Health, alive flags and positions of every unit (allies first) of a ``smax_v0`` env's current battle."""
    state = env._state.state
    return np.asarray(state.unit_health), np.asarray(state.unit_alive), np.asarray(state.unit_positions)


def touching_walls(positions: np.ndarray, width: float, height: float) -> np.ndarray:
    """Which positions touch the map's edge, as SMAX's ``_kill_agents_touching_walls`` tests it."""
    return (positions <= 0.0).any(-1) | (positions >= np.array([width, height])).any(-1)


def out_of_sight(alive: np.ndarray, positions: np.ndarray, sight_ranges: np.ndarray, n_allies: int) -> bool:
    """
    Whether no living ally sees a living enemy (SMAX's sight test: distance below the ally's sight range).

    :param sight_ranges: every unit's sight range (allies first)
    """
    allies, enemies = np.flatnonzero(alive[:n_allies]), n_allies + np.flatnonzero(alive[n_allies:])
    distances = np.linalg.norm(positions[allies, None] - positions[None, enemies], axis=-1)
    return not (distances < sight_ranges[allies, None]).any()


def firing_counts(actions: dict[str, int], masks: dict[str, np.ndarray], enemy_health: np.ndarray) -> dict[str, int]:
    """
    The firing measures' counts at one step of the allies in ``actions`` (alive allies only).

    :param masks: their available actions (attack ``i`` is action ``FIRST_ATTACK + i``)
    :param enemy_health: every enemy's health before the step
    """
    counts = dict.fromkeys(("able", "fired", "weakest", "multi_attack_steps", "same_target_steps"), 0)
    targets = []
    for agent, action in actions.items():
        in_range = np.flatnonzero(masks[agent][FIRST_ATTACK:])
        if len(in_range) == 0:
            continue
        counts["able"] += 1
        if action >= FIRST_ATTACK:
            target = action - FIRST_ATTACK
            counts["fired"] += 1
            counts["weakest"] += int(enemy_health[target] <= enemy_health[in_range].min())
            targets.append(target)
    if len(targets) >= 2:
        counts["multi_attack_steps"] += 1
        counts["same_target_steps"] += int(len(set(targets)) == 1)
    return counts


def play(env: Any, policy: Policy, episodes: int) -> dict[str, float]:
    """The measures of the module docstring for ``policy`` over ``episodes`` episodes of ``env`` (``smax_v0``)."""
    smax = env.core.env
    n_allies = smax.num_allies
    totals: Counter[str] = Counter()
    ends = {"won": 0, "lost": 0, "timed_out": 0, "timed_out_out_of_sight": 0}
    lengths = []
    for episode in range(episodes):
        observations, infos = env.reset(seed=EVAL_SEED_OFFSET + episode)
        length = 0
        while env.agents:
            health, alive, _ = unit_state(env)
            acting = [agent for agent in env.agents if infos[agent]["alive"]]
            masks = {agent: infos[agent]["action_mask"] for agent in acting}
            actions = policy({agent: observations[agent] for agent in acting}, masks, length == 0)
            totals.update(firing_counts(actions, masks, health[n_allies:]))
            observations, _, _, truncations, infos = env.step(actions)
            _, alive_after, positions = unit_state(env)
            died = alive[:n_allies] & ~alive_after[:n_allies]
            at_walls = touching_walls(positions[:n_allies], smax.map_width, smax.map_height)
            totals["wall_deaths"] += int((died & at_walls).sum())
            totals["combat_deaths"] += int((died & ~at_walls).sum())
            totals["enemies_killed"] += int((alive[n_allies:] & ~alive_after[n_allies:]).sum())
            length += 1
        first = env.possible_agents[0]
        won = bool(infos[first]["won"])
        ends["won" if won else "timed_out" if truncations[first] else "lost"] += 1
        if truncations[first] and not won:
            sight_ranges = np.asarray(smax.unit_type_sight_ranges)[np.asarray(env._state.state.unit_types)]
            ends["timed_out_out_of_sight"] += int(out_of_sight(alive_after, positions, sight_ranges, n_allies))
        lengths.append(length)

    def share(part: str, whole: str) -> float:
        return totals[part] / totals[whole] if totals[whole] else float("nan")

    return {
        **{name: count / episodes for name, count in ends.items()},
        "episodes": episodes,
        "mean_length": float(np.mean(lengths)),
        "ally_deaths_by_walls": totals["wall_deaths"] / episodes,
        "ally_deaths_in_combat": totals["combat_deaths"] / episodes,
        "enemies_killed": totals["enemies_killed"] / episodes,
        "fires_when_able": share("fired", "able"),
        "same_target": share("same_target_steps", "multi_attack_steps"),
        "weakest_target": share("weakest", "fired"),
    }


def team_policy(team: Any, deterministic: bool) -> Policy:
    """A trained team's actions; its messages reach the others at the next step (live channel)."""
    inbox: dict[str, Any] = {}

    def act(observations: dict[str, np.ndarray], masks: dict[str, np.ndarray], start: bool) -> dict[str, int]:
        nonlocal inbox
        actions, messages = team.predict(
            observations, None if start else inbox, deterministic=deterministic, episode_start=start, action_masks=masks
        )
        inbox = messages
        return {agent: int(action) for agent, action in actions.items()}

    return act


def reference_policy(name: str, env: Any, seed: int = 0) -> Policy:
    """``focus_fire`` or ``random`` (uniform over the available actions) of ``benchmarks.references.smax_references``."""
    smax, rng = env.core.env, np.random.default_rng(seed)
    layout = (smax.num_allies, smax.num_enemies, len(smax.unit_features))

    def act(observations: dict[str, np.ndarray], masks: dict[str, np.ndarray], start: bool) -> dict[str, int]:
        if name == "random":
            return {agent: int(rng.choice(np.flatnonzero(masks[agent]))) for agent in observations}
        return {agent: focus_fire_action(observations[agent], masks[agent], *layout) for agent in observations}

    return act


def main() -> None:
    parser = argparse.ArgumentParser(
        prog=f"python -m {__spec__.name}", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("teams", nargs="*", type=Path, help="saved teams (FDMARL.save directories)")
    parser.add_argument("--scenario", default="3m")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--sampled", action="store_true", help="sample the teams' actions instead of their modes")
    parser.add_argument(
        "--env-kwargs", nargs="+", action=StoreDict, default={}, help="smax_v0 options, e.g. walls_cause_death:false"
    )
    parser.add_argument("--out", type=Path, default=DEFAULT_OUTPUT)
    args = parser.parse_args()

    from sb3_fdmarl import FDMARL
    from sb3_fdmarl.envs import make

    def env_fn():
        return make(f"smax-{args.scenario}", **args.env_kwargs)

    env = env_fn()
    policies: dict[str, Policy] = {name: reference_policy(name, env) for name in ("focus_fire", "random")}
    for path in args.teams:
        team = FDMARL.load(path, env_fn=env_fn, n_envs=1)
        policies[str(path)] = team_policy(team, not args.sampled)
    report: dict[str, Any] = {
        "benchmark": "smax_diagnosis",
        "date": time.strftime("%Y-%m-%d"),
        "commit": provenance.git_commit(),
        "command": provenance.command_line(),
        "scenario": args.scenario,
        "env_kwargs": args.env_kwargs,
        "deterministic_teams": not args.sampled,
        "policies": {},
    }
    for name, policy in policies.items():
        report["policies"][name] = measures = play(env, policy, args.episodes)
        print(f"{name}: " + ", ".join(f"{key} {value:.3g}" for key, value in measures.items()))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
