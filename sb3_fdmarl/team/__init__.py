"""The team trainer: the orchestrator (:class:`FDMARL`), its engines and a team's files.

- ``trainer``: :class:`FDMARL` (its construction, save and load), with ``rollout`` (the round-robin rollout loop),
  ``learning`` (``learn``) and ``inference`` (``predict``);
- ``engines``: :class:`LoopEngine` (every agent's own SB3 methods, the reference) and :class:`StackedEngine`;
- ``ray_engine``: every agent in a Ray actor of its own (``engine="ray"``), running ``agent_learner``, an agent's own
  half of a rollout (which the local engines' rollout uses too);
- ``stacked_group`` and ``stacked_layers``: agents of one architecture as batched calls over their own weights;
- ``spaces``: what one agent sees; ``persistence``: save and load of a team folder.
"""

from sb3_fdmarl.team.engines import ENGINES, LoopEngine, StackedEngine
from sb3_fdmarl.team.persistence import MANIFEST_FILE, MANIFEST_FORMAT
from sb3_fdmarl.team.spaces import EnvFn, agent_input_space, channels_last_image
from sb3_fdmarl.team.trainer import FDMARL

__all__ = [
    "ENGINES",
    "FDMARL",
    "MANIFEST_FILE",
    "MANIFEST_FORMAT",
    "EnvFn",
    "LoopEngine",
    "StackedEngine",
    "agent_input_space",
    "channels_last_image",
]
