"""
The scripted Traffic Junction references of ``benchmarks.runners.traffic_junction`` (and of the Traffic Junction tasks
of ``benchmarks.runners.communication``): always-gas, uniform random actions and ``informed`` (privileged: what a
perfect channel allows, see :func:`informed`). Each maps the env (its state, for ``informed``) and a generator to the
actions of every car on the road.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from pettingzoo import ParallelEnv

from sb3_fdmarl.envs.traffic_junction_v0 import BRAKE, GAS

ScriptedPolicy = Callable[[ParallelEnv, np.random.Generator], dict[str, int]]


def always_gas(env: ParallelEnv, rng: np.random.Generator) -> dict[str, int]:
    return dict.fromkeys(env.agents, GAS)


def uniform_random(env: ParallelEnv, rng: np.random.Generator) -> dict[str, int]:
    return {agent: int(rng.choice((GAS, BRAKE))) for agent in env.agents}


def informed(env: ParallelEnv, rng: np.random.Generator) -> dict[str, int]:
    """
    Privileged (reads the env's state): every car knows every car's cell, and all follow one convention: gas
    unless the move would end on a cell another car ends on, the car further along its route first (then the lower
    route id, then the lower slot). A message sent after the sender's move can tell its cell to every receiver at
    the next decision, so this is what a perfect channel allows a decentralized team (a car that arrived this step
    has sent nothing yet, but it sits on its entry cell, behind every car of its lane). Collision-free where no car
    arrives onto an occupied entry cell (version 0); in version 1 a car braking on its entry cell can still be hit.
    """
    base = env.unwrapped
    slots = np.flatnonzero(base.alive)
    route, position = base.route_id[slots], base.route_pos[slots]
    cells = base._car_cells()[slots]
    leaving = position + 1 >= base.route_len[route]
    targets = np.where(leaving, -1, base.route_cells[route, np.minimum(position + 1, base.route_len[route] - 1)])
    order = np.lexsort((slots, route, -position))
    gas = np.ones(len(slots), dtype=bool)
    changed = True
    while changed:  # a brake only ever turns gas into brake: at most one pass per car
        changed, claimed = False, set(cells[~gas].tolist())
        for k in order:
            if not gas[k] or leaving[k]:
                continue
            if targets[k] in claimed:
                gas[k], changed = False, True
                claimed.add(int(cells[k]))
            else:
                claimed.add(int(targets[k]))
    actions = dict.fromkeys(env.agents, GAS)
    actions.update({env.possible_agents[slot]: GAS if go else BRAKE for slot, go in zip(slots, gas, strict=True)})
    return actions


REFERENCES: dict[str, ScriptedPolicy] = {"always_gas": always_gas, "random": uniform_random, "informed": informed}
