"""A team on disk: a folder with one ordinary SB3 zip per agent and ``manifest.json``."""

import json
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import torch as th
from gymnasium import spaces

from sb3_fdmarl.agent_env import AgentSpaceVecEnv
from sb3_fdmarl.comm_a2c import CommA2C
from sb3_fdmarl.policies import CommActorCriticPolicy
from sb3_fdmarl.version import __version__

MANIFEST_FILE = "manifest.json"
MANIFEST_FORMAT = "sb3_fdmarl.team/1"
TEMPORARY_SUFFIX, REPLACED_SUFFIX = ".saving", ".replaced"


class SavedTeam(Protocol):
    """What a team's folder is written from (``FDMARL`` has it)."""

    agents: dict[str, CommA2C]
    policy: str | type[CommActorCriticPolicy]
    possible_agents: list[str]
    comm_dim: int
    window: int
    n_envs: int
    num_timesteps: int
    seed: int | None


@dataclass(frozen=True)
class SavedAgent:
    """What the manifest records of one agent's saved zip."""

    file: str  # the zip's name in the team folder
    observation_space: str  # repr of its input space
    action_space: str  # repr of its action space
    message_privacy: dict[str, Any] | None  # what its messages reveal, at most (sb3_fdmarl.message_privacy)


AgentSaver = Callable[[str], dict[str, SavedAgent]]  # saves every agent's zip into a folder


def save_agents(agents: dict[str, CommA2C], folder: str) -> dict[str, SavedAgent]:
    """Save every agent's own zip into ``folder``."""
    saved = {}
    for agent_id, agent in agents.items():
        agent.save(os.path.join(folder, f"{agent_id}.zip"))
        mechanism = agent.message_mechanism
        privacy = None if mechanism is None else mechanism.state()
        saved[agent_id] = SavedAgent(f"{agent_id}.zip", repr(agent.observation_space), repr(agent.action_space), privacy)
    return saved


def save_team(team: SavedTeam, path: str | os.PathLike, agent_saver: AgentSaver | None = None) -> None:
    """
    Write every agent's own zip (its parameters only) and the manifest into the folder ``path``.

    The folder is written next to ``path`` under a temporary name and renamed into place, an older save at
    ``path`` only after the new one is complete: a process killed mid-save leaves the old folder or the new one,
    never a half-written one under ``path``.

    :param team: the team
    :param path: the folder
    :param agent_saver: saves the agents' zips into a folder (default: :func:`save_agents` of ``team.agents``; the
        Ray engine's actors save their own)
    """
    path = os.fspath(path)
    temporary = f"{path}{TEMPORARY_SUFFIX}"
    shutil.rmtree(temporary, ignore_errors=True)
    os.makedirs(temporary)
    _write_team(team, temporary, agent_saver or (lambda folder: save_agents(team.agents, folder)))
    if os.path.isdir(path):
        replaced = f"{path}{REPLACED_SUFFIX}"
        shutil.rmtree(replaced, ignore_errors=True)
        os.replace(path, replaced)
        os.replace(temporary, path)
        shutil.rmtree(replaced)
    else:
        os.replace(temporary, path)


def _write_team(team: SavedTeam, path: str, agent_saver: AgentSaver) -> None:
    saved = agent_saver(path)
    policy = team.policy
    manifest = {
        "format": MANIFEST_FORMAT,
        "sb3_fdmarl_version": __version__,
        "policy": policy if isinstance(policy, str) else f"{policy.__module__}.{policy.__qualname__}",
        "possible_agents": team.possible_agents,
        "agent_files": {agent_id: agent.file for agent_id, agent in saved.items()},
        "comm_dim": team.comm_dim,
        "window": team.window,
        "n_envs": team.n_envs,
        "num_timesteps": team.num_timesteps,
        "seed": team.seed,
        "observation_spaces": {agent_id: agent.observation_space for agent_id, agent in saved.items()},
        "action_spaces": {agent_id: agent.action_space for agent_id, agent in saved.items()},
        # what each agent's messages reveal, at most (sb3_fdmarl.message_privacy); informative, not read back
        "message_privacy": {
            agent_id: agent.message_privacy for agent_id, agent in saved.items() if agent.message_privacy is not None
        },
    }
    with open(os.path.join(path, MANIFEST_FILE), "w") as file:
        json.dump(manifest, file, indent=2)


def read_manifest(path: str | os.PathLike) -> dict[str, Any]:
    """
    The manifest of a team folder, validated: its format, a built-in policy, the types of its fields, agent ids,
    and agent file names that are plain ``.zip`` names inside the folder (no path traversal, no links out).

    :raises ValueError: naming the first bad field and what is allowed
    """
    if not os.path.exists(path):
        raise ValueError(f"no saved team at {path!s}: the folder does not exist")
    if not os.path.isdir(path):
        raise ValueError(f"{path!s} is a file, not a saved team: FDMARL.save writes a folder (a manifest, a zip per agent)")
    manifest_path = os.path.join(path, MANIFEST_FILE)
    if not os.path.isfile(manifest_path):
        raise ValueError(f"{path!s} is not an FD-MARL team folder: {MANIFEST_FILE} is missing")
    try:
        with open(manifest_path) as file:
            manifest = json.load(file)
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"{manifest_path} is not valid JSON: {error}") from error
    if not isinstance(manifest, dict) or manifest.get("format") != MANIFEST_FORMAT:
        found = manifest.get("format") if isinstance(manifest, dict) else type(manifest).__name__
        raise ValueError(f"unsupported team format {found!r} in {manifest_path}; expected {MANIFEST_FORMAT!r}")
    for key, expected, allowed in MANIFEST_FIELDS:
        if key not in manifest or not _has_type(key, manifest[key], expected):
            raise ValueError(f"{manifest_path}: field {key!r} must be {allowed}, got {manifest.get(key)!r}")
    if manifest["policy"] not in CommA2C.policy_aliases:
        raise ValueError(f"team saved with custom policy {manifest['policy']!r}: load its agents with CommA2C.load instead")
    agents, files = manifest["possible_agents"], manifest["agent_files"]
    if not all(isinstance(agent_id, str) for agent_id in agents) or len(set(agents)) != len(agents):
        raise ValueError(f"{manifest_path}: possible_agents must be distinct strings, got {agents!r}")
    if sorted(files) != sorted(agents):
        raise ValueError(f"{manifest_path}: agent_files must name one file per agent of {agents}, got {sorted(files)}")
    folder = os.path.realpath(path)
    for agent_id, name in files.items():
        inside = isinstance(name, str) and os.path.dirname(os.path.realpath(os.path.join(folder, name))) == folder
        if not (inside and name.endswith(".zip") and os.path.basename(name) == name and not name.startswith(".")):
            raise ValueError(
                f"{manifest_path}: agent_files[{agent_id!r}] = {name!r} is not allowed: it must be a plain '<name>.zip' "
                "inside the team folder"
            )
    return manifest


MANIFEST_FIELDS: tuple[tuple[str, type | tuple[type, ...], str], ...] = (
    ("policy", str, "a policy name"),
    ("possible_agents", list, "a list of agent ids"),
    ("agent_files", dict, "a dict agent id -> file name"),
    ("comm_dim", int, "an integer >= 0"),
    ("window", int, "an integer >= 1"),
    ("n_envs", int, "an integer >= 1"),
    ("num_timesteps", int, "an integer >= 0"),
    ("seed", (int, type(None)), "an integer or null"),
)
MANIFEST_MINIMUMS = {"comm_dim": 0, "window": 1, "n_envs": 1, "num_timesteps": 0}


def _has_type(key: str, value: Any, expected: type | tuple[type, ...]) -> bool:
    if isinstance(value, bool) or not isinstance(value, expected):
        return False
    return not isinstance(value, int) or value >= MANIFEST_MINIMUMS.get(key, value)


def check_saved_agents(possible_agents: list[str], manifest: dict[str, Any]) -> None:
    """Reject a team saved for other agents than the env's ``possible_agents``."""
    if possible_agents != manifest["possible_agents"]:
        raise ValueError(
            f"the env's agents {possible_agents} do not match the saved team's agents {manifest['possible_agents']}"
        )


def load_agents(
    possible_agents: list[str],
    agent_spaces: Callable[[str], tuple[spaces.Space, spaces.Space]],
    n_envs: int,
    path: str | os.PathLike,
    manifest: dict[str, Any],
    device: th.device | str,
    tensorboard_log: str | None,
    verbose: int,
    trusted: bool = False,
) -> dict[str, CommA2C]:
    """
    Load every agent's zip onto the spaces the env gives that agent.

    :param possible_agents: the env's agent ids (they must be the saved team's)
    :param agent_spaces: an agent's input and action spaces on this env
    :param n_envs: env copies the loaded agents step
    :param path: the team folder
    :param manifest: its :func:`read_manifest`
    :param trusted: see ``CommA2C.load``
    """
    check_saved_agents(possible_agents, manifest)
    agents = {}
    for agent_id in possible_agents:
        observation_space, action_space = agent_spaces(agent_id)
        try:
            agents[agent_id] = CommA2C.load(
                os.path.join(path, manifest["agent_files"][agent_id]),
                env=AgentSpaceVecEnv(observation_space, action_space, n_envs),
                device=device,
                tensorboard_log=tensorboard_log,
                verbose=verbose,
                trusted=trusted,
            )
        except ValueError as error:
            raise type(error)(f"cannot load agent {agent_id!r} onto this env: {error}") from error
    return agents
