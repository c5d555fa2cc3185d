"""A team on disk: a folder with one ordinary SB3 zip per agent and ``manifest.json``."""

import json
import os
from typing import TYPE_CHECKING, Any

import torch as th

import sb3_fdmarl
from sb3_fdmarl.agent_env import AgentSpaceVecEnv
from sb3_fdmarl.comm_a2c import CommA2C

if TYPE_CHECKING:
    from sb3_fdmarl.team.trainer import FDMARL

MANIFEST_FILE = "manifest.json"
MANIFEST_FORMAT = "sb3_fdmarl.team/1"


def save_team(team: "FDMARL", path: str | os.PathLike) -> None:
    """Write every agent's own zip (its parameters only) and the manifest into the folder ``path``."""
    os.makedirs(path, exist_ok=True)
    agent_files = {}
    for agent_id, agent in team.agents.items():
        agent_files[agent_id] = f"{agent_id}.zip"
        agent.save(os.path.join(path, agent_files[agent_id]))
    policy = team.policy
    manifest = {
        "format": MANIFEST_FORMAT,
        "sb3_fdmarl_version": sb3_fdmarl.__version__,
        "policy": policy if isinstance(policy, str) else f"{policy.__module__}.{policy.__qualname__}",
        "possible_agents": team.possible_agents,
        "agent_files": agent_files,
        "comm_dim": team.comm_dim,
        "window": team.window,
        "n_envs": team.n_envs,
        "num_timesteps": team.num_timesteps,
        "seed": team.seed,
        "observation_spaces": {agent_id: repr(agent.observation_space) for agent_id, agent in team.agents.items()},
        "action_spaces": {agent_id: repr(agent.action_space) for agent_id, agent in team.agents.items()},
    }
    with open(os.path.join(path, MANIFEST_FILE), "w") as file:
        json.dump(manifest, file, indent=2)


def read_manifest(path: str | os.PathLike) -> dict[str, Any]:
    """The manifest of a team folder, checked for its format and a built-in policy."""
    manifest_path = os.path.join(path, MANIFEST_FILE)
    if not os.path.isfile(manifest_path):
        raise ValueError(f"{path!s} is not an FD-MARL team folder: {MANIFEST_FILE} is missing")
    with open(manifest_path) as file:
        manifest = json.load(file)
    if manifest.get("format") != MANIFEST_FORMAT:
        raise ValueError(
            f"unsupported team format {manifest.get('format')!r} in {manifest_path}; expected {MANIFEST_FORMAT!r}"
        )
    if manifest["policy"] not in CommA2C.policy_aliases:
        raise ValueError(f"team saved with custom policy {manifest['policy']!r}: load its agents with CommA2C.load instead")
    return manifest


def load_agents(
    team: "FDMARL",
    path: str | os.PathLike,
    manifest: dict[str, Any],
    device: th.device | str,
    tensorboard_log: str | None,
    verbose: int,
) -> dict[str, CommA2C]:
    """Load every agent's zip onto the spaces ``team``'s env gives that agent."""
    if team.possible_agents != manifest["possible_agents"]:
        raise ValueError(
            f"the env's agents {team.possible_agents} do not match the saved team's agents {manifest['possible_agents']}"
        )
    agents = {}
    for agent_id in team.possible_agents:
        observation_space, action_space = team.agent_spaces(agent_id)
        try:
            agents[agent_id] = CommA2C.load(
                os.path.join(path, manifest["agent_files"][agent_id]),
                env=AgentSpaceVecEnv(observation_space, action_space, team.n_envs),
                device=device,
                tensorboard_log=tensorboard_log,
                verbose=verbose,
            )
        except ValueError as error:
            raise ValueError(f"cannot load agent {agent_id!r} onto this env: {error}") from error
    return agents
