"""mpe2 tasks with the env's own ``say`` channel taken out of the agents' actions, for learners with their own channel.

With discrete actions, an mpe2 agent that both moves and speaks picks one of ``5 * dim_c`` actions, ``say * 5 +
move`` (mpe2's ``SimpleEnv._set_action``): on ``simple_reference_v3`` 50 actions of which the move is what the
reward depends on. A learner that talks through sb3_fdmarl's messages does not need the env's channel, and a
categorical over 50 actions spreads its entropy bonus and its exploration over ten copies of each move.
:class:`MovesOnly` gives such agents the five moves only and always says the same symbol, so the partner hears a
constant (its observation is unchanged in shape). Agents that cannot move (the speaker of ``simple_speaker_listener``)
or are silent keep their action space.
"""

from __future__ import annotations

from typing import Any

from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils import BaseParallelWrapper

from sb3_fdmarl.envs.aec_parallel_step import parallel_step_function

N_MOVES = 5
"""mpe2's discrete moves in 2-D: none, -x, +x, -y, +y"""


class MovesOnly(BaseParallelWrapper):
    """
    An mpe2 parallel env (discrete actions) whose moving, speaking agents choose a move only; they say ``say``.

    :param env: an mpe2 parallel env made with ``continuous_actions=False``
    :param say: the symbol every such agent always says (``0 <= say < dim_c``)
    :raises ValueError: if ``env`` is not such an env, no agent both moves and speaks, or ``say`` is out of range
    """

    def __init__(self, env: ParallelEnv, say: int = 0):
        super().__init__(env)
        world = getattr(env.unwrapped, "world", None)
        if world is None or getattr(env.unwrapped, "continuous_actions", True):
            raise ValueError(f"MovesOnly needs an mpe2 env with continuous_actions=False, got {env}.")
        if world.dim_p != 2:
            raise ValueError(f"MovesOnly knows mpe2's {N_MOVES} moves in 2-D, got a world with dim_p={world.dim_p}.")
        if not 0 <= say < world.dim_c:
            raise ValueError(f"say={say} must be a symbol of the env's channel, 0 <= say < {world.dim_c}.")
        self.say = say
        self.moving_speakers = {agent.name for agent in world.agents if agent.movable and not agent.silent}
        if not self.moving_speakers:
            raise ValueError(f"No agent of {env} both moves and speaks: MovesOnly would change nothing.")
        self._move_space: spaces.Discrete = spaces.Discrete(N_MOVES)
        self._inner_step = parallel_step_function(env)

    def action_space(self, agent: str) -> spaces.Space:
        return self._move_space if agent in self.moving_speakers else self.env.action_space(agent)

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        env_actions = {}
        for agent, action in actions.items():
            if agent in self.moving_speakers:
                if not 0 <= int(action) < N_MOVES:
                    raise ValueError(f"{agent}'s action {action} is not a move, 0 <= move < {N_MOVES}.")
                action = self.say * N_MOVES + int(action)
            env_actions[agent] = action
        return self._inner_step(env_actions)


def simple_reference_moves(
    local_ratio: float = 0.5,
    max_cycles: int = 25,
    render_mode: str | None = None,
    dynamic_rescaling: bool = True,
) -> ParallelEnv:
    """
    mpe2's ``simple_reference_v3`` (discrete actions) where each agent only moves (:class:`MovesOnly`).

    :param local_ratio: mpe2's weight of the agent's local reward against the global one
    :param max_cycles: the episode length
    :param render_mode: mpe2's render mode
    :param dynamic_rescaling: mpe2's rescaling of rendered sizes
    :return: the wrapped parallel env
    """
    from mpe2 import simple_reference_v3

    env = simple_reference_v3.parallel_env(
        local_ratio=local_ratio,
        max_cycles=max_cycles,
        continuous_actions=False,
        render_mode=render_mode,
        dynamic_rescaling=dynamic_rescaling,
    )
    return MovesOnly(env)
