"""
Signalling probe: how much of a sender's private variable its messages carry.

:func:`collect_messages` plays episodes with live messages (through :func:`~sb3_fdmarl.evaluation.evaluate_team`)
and keeps, per sender and step, the message it sent and its private variable (``private_fn`` of its observation).
:func:`signalling_probe` fits a ridge regression from messages to that variable on the steps of some episodes and
reports its R² on the *other* episodes (split by episode: one layout's steps never sit on both sides), next to the
same probe with the targets shuffled across steps (the null). It tells what a message *says*; whether receivers
*use* it is what :func:`~sb3_fdmarl.evaluation.channel_values` measures, by intervening on the channel.
:func:`message_sources` asks where a message comes from: how much of it a ridge regression predicts from the sender's
inbox and how much from its own observation (an echo of what the sender heard scores high on the first, low on the
second).
"""

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from pettingzoo import ParallelEnv

from sb3_fdmarl.envs.grid_meet_v0 import GridMeetEnv
from sb3_fdmarl.envs.grid_meet_v2 import GridMeetV2Env
from sb3_fdmarl.envs.traffic_junction_v0 import TrafficJunctionEnv
from sb3_fdmarl.evaluation import EnvFn, Team, evaluate_team

PrivateFn = Callable[[str, np.ndarray], np.ndarray]


@dataclass
class MessageSamples:
    """
    One sender's steps: ``messages`` ``(n, comm_dim)``, ``targets`` ``(n, d)``, their ``episodes`` ``(n,)``, and what
    the sender acted on: its flattened ``observations`` ``(n, obs_dim)`` and its ``inboxes`` ``(n, n_others *
    comm_dim)`` (the others' messages in ``possible_agents`` order, zeros for a sender that sent nothing).
    """

    messages: np.ndarray
    targets: np.ndarray
    episodes: np.ndarray
    observations: np.ndarray
    inboxes: np.ndarray


class _RecordingTeam:
    """Acts as ``team`` and records, per sender, each message it sends with ``private_fn`` of its observation."""

    def __init__(self, team: Team, private_fn: PrivateFn):
        self.team, self.private_fn, self.episode = team, private_fn, -1
        self.possible_agents, self.comm_dim = list(team.possible_agents), team.comm_dim
        self.records: dict[str, list[tuple[np.ndarray, np.ndarray, int, np.ndarray, np.ndarray]]] = {}

    def predict(
        self,
        observations: dict[str, np.ndarray],
        inbox: dict[str, np.ndarray] | None = None,
        deterministic: bool = False,
        episode_start: bool = False,
        action_masks: dict[str, np.ndarray] | None = None,
    ) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        self.episode += episode_start
        mask_argument = {"action_masks": action_masks} if action_masks else {}
        actions, messages = self.team.predict(
            observations, inbox, deterministic=deterministic, episode_start=episode_start, **mask_argument
        )
        silent = np.zeros(self.comm_dim)
        for sender, message in messages.items():
            target = np.atleast_1d(np.asarray(self.private_fn(sender, observations[sender]), dtype=np.float64))
            heard = [np.asarray((inbox or {}).get(other, silent), np.float64).ravel() for other in self.possible_agents]
            own_inbox = np.concatenate([m for other, m in zip(self.possible_agents, heard, strict=True) if other != sender])
            own_observation = np.asarray(observations[sender], dtype=np.float64).ravel()
            record = (np.asarray(message, dtype=np.float64).ravel(), target, self.episode, own_observation, own_inbox)
            self.records.setdefault(sender, []).append(record)
        return actions, messages


def collect_messages(
    team: Team,
    env_fn: EnvFn,
    private_fn: PrivateFn,
    n_episodes: int = 20,
    seed: int | None = 0,
    deterministic: bool = True,
) -> dict[str, MessageSamples]:
    """
    Play ``n_episodes`` episodes with live messages and record, per sender and step, what it sent and its private variable.

    :param team: the team (only ``predict``, ``possible_agents`` and ``comm_dim`` are used)
    :param env_fn: builds the env
    :param private_fn: ``private_fn(agent_id, observation)`` -> the sender's private variable at that step (a
        vector), read from the observation the sender acted on; see :func:`private_variable_fn`
    :param n_episodes: number of episodes (episode ``i`` is reset with ``seed + i``)
    :param seed: seed of the first reset
    :param deterministic: use the modes of the action and message distributions
    :return: ``{sender: MessageSamples}`` for every agent that sent at least one message (empty when ``comm_dim == 0``)
    """
    recorder = _RecordingTeam(team, private_fn)
    evaluate_team(recorder, env_fn, n_episodes=n_episodes, deterministic=deterministic, seed=seed)
    samples = {}
    for sender, records in recorder.records.items():
        messages, targets, episodes, observations, inboxes = zip(*records, strict=True)
        samples[sender] = MessageSamples(
            np.stack(messages), np.stack(targets), np.array(episodes), np.stack(observations), np.stack(inboxes)
        )
    return samples


def private_variable_fn(env: ParallelEnv) -> PrivateFn:
    """
    The private variable of a sender in ``env``'s family, read from its observation.

    - grid_meet (v0, v1): its normalised position ``(row, col) / (size - 1)``, the last 2 entries of its observation
      (grid_meet_v2 observes no position: a ``ValueError``);
    - Traffic Junction (v0, v1): ``route_id / (n_routes - 1)`` (``obs[1]``) and its normalised location
      ``(row, col) / (size - 1)``, decoded from the location word of the centre cell of its window.

    :param env: an env of the family (only read, e.g. ``env_fn()``)
    :return: ``private_fn(agent_id, observation)``
    """
    base = env.unwrapped
    if isinstance(base, GridMeetV2Env):
        raise ValueError("grid_meet_v2 observes no position (only its 3x3 window): pass your own private_fn")
    if isinstance(base, GridMeetEnv):
        return lambda agent_id, observation: np.asarray(observation[-2:], dtype=np.float64)
    if isinstance(base, TrafficJunctionEnv):
        cells = np.argwhere(base.road) / max(base.size - 1, 1)  # road words are numbered in row-major order
        width, centre = base.n_words + 1, ((2 * base.vision + 1) ** 2) // 2

        def traffic_junction(agent_id: str, observation: np.ndarray) -> np.ndarray:
            word = int(np.argmax(observation[2 + centre * width : 2 + centre * width + base.n_words]))
            if word >= len(cells):
                raise ValueError(f"{agent_id}'s own cell is off-road: not the observation of an alive car")
            return np.concatenate([[observation[1]], cells[word]]).astype(np.float64)

        return traffic_junction
    raise ValueError(f"no private variable known for {type(base).__name__}; pass your own private_fn")


def split_by_episode(episodes: np.ndarray, test_fraction: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """
    The train and test episodes of a sample, drawn at random (``test_fraction`` of them held out, at least one on each
    side), so that one episode's steps never sit on both sides.

    :param episodes: ``(n,)`` the episode of each step
    :param test_fraction: share of the episodes held out
    :param rng: the generator of the draw
    :return: the sorted train episodes and test episodes
    """
    unique = rng.permutation(np.unique(episodes))
    if len(unique) < 2:
        raise ValueError(f"the probe splits by episode: it needs samples from >= 2 episodes, got {len(unique)}")
    n_test = min(max(1, round(test_fraction * len(unique))), len(unique) - 1)
    return np.sort(unique[n_test:]), np.sort(unique[:n_test])


def _ridge_r2(x_train: np.ndarray, y_train: np.ndarray, x_test: np.ndarray, y_test: np.ndarray, ridge: float) -> np.ndarray:
    """Held-out R² per target dim of a ridge fit on standardised inputs (NaN where the test targets equal the train mean)."""
    x_mean, y_mean, x_std = x_train.mean(axis=0), y_train.mean(axis=0), x_train.std(axis=0)
    x_std[x_std < 1e-12] = 1.0
    xc = (x_train - x_mean) / x_std
    weights = np.linalg.solve(xc.T @ xc + ridge * len(xc) * np.eye(xc.shape[1]), xc.T @ (y_train - y_mean))
    prediction = (x_test - x_mean) / x_std @ weights + y_mean
    total = ((y_test - y_mean) ** 2).sum(axis=0)  # baseline: the train mean
    residual = ((y_test - prediction) ** 2).sum(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(total > 1e-12, 1.0 - residual / np.where(total > 1e-12, total, 1.0), np.nan)


def _mean(r2: np.ndarray) -> float:
    return float(np.nanmean(r2)) if np.isfinite(r2).any() else float("nan")


def signalling_probe(
    messages: np.ndarray,
    targets: np.ndarray,
    episodes: np.ndarray,
    test_fraction: float = 0.3,
    ridge: float = 1e-3,
    n_shuffles: int = 5,
    seed: int | None = 0,
) -> dict[str, Any]:
    """
    Held-out R² of a ridge regression from one sender's messages to its private variable, and a shuffled-label null.

    The episodes are split at random into train and test episodes (``test_fraction`` of them, at least one on each
    side); the regression is fitted on the train steps with an intercept, on inputs standardised by their train
    std, with penalty ``ridge * n_train`` (closed form), and scored on the test steps: out-of-sample R² per target
    dim, ``1 - SS_res / SS_tot`` with ``SS_tot`` taken around the *train* mean, so predicting the train mean scores
    0 whatever the episodes' positions (the test mean would make messages of pure noise score far below 0 when
    train and test layouts differ). The null repeats the probe ``n_shuffles`` times with the targets permuted
    across all steps (same split): it sits near 0, and a live R² well above it means the messages carry the variable.

    :param messages: ``(n, comm_dim)`` messages
    :param targets: ``(n,)`` or ``(n, d)`` private variable at the same steps
    :param episodes: ``(n,)`` episode of each step
    :param test_fraction: share of the episodes held out
    :param ridge: penalty per train sample on the standardised inputs
    :param n_shuffles: number of shuffled-label fits
    :param seed: seed of the split and the shuffles
    :return: ``{"r2": per dim, "r2_mean", "null_r2": (n_shuffles, d), "null_mean", "null_std", "n_train",
        "n_test", "train_episodes", "test_episodes"}``
    """
    x, y, ep = np.asarray(messages, np.float64), np.asarray(targets, np.float64), np.asarray(episodes)
    y = y[:, None] if y.ndim == 1 else y
    if x.ndim != 2 or y.ndim != 2 or ep.ndim != 1 or not len(x) == len(y) == len(ep):
        raise ValueError(f"messages (n, k), targets (n, d), episodes (n,) expected, got {x.shape}, {y.shape}, {ep.shape}")
    if not 0.0 < test_fraction < 1.0 or n_shuffles < 1:
        raise ValueError(f"test_fraction must be in (0, 1) and n_shuffles >= 1, got {test_fraction}, {n_shuffles}")
    rng = np.random.default_rng(seed)
    train_episodes, test_episodes = split_by_episode(ep, test_fraction, rng)
    train, test = np.isin(ep, train_episodes), np.isin(ep, test_episodes)
    if train.sum() < 2 or test.sum() < 2:
        raise ValueError(
            f"too few samples for the probe: {int(train.sum())} train and {int(test.sum())} test steps (>= 2 each)"
        )
    r2 = _ridge_r2(x[train], y[train], x[test], y[test], ridge)
    null_r2 = np.empty((n_shuffles, y.shape[1]))
    for shuffle in range(n_shuffles):
        shuffled = y[rng.permutation(len(y))]
        null_r2[shuffle] = _ridge_r2(x[train], shuffled[train], x[test], shuffled[test], ridge)
    null_means = np.array([_mean(row) for row in null_r2])
    return {
        "r2": r2,
        "r2_mean": _mean(r2),
        "null_r2": null_r2,
        "null_mean": float(null_means.mean()),
        "null_std": float(null_means.std()),
        "n_train": int(train.sum()),
        "n_test": int(test.sum()),
        "train_episodes": train_episodes,
        "test_episodes": test_episodes,
    }


def message_sources(
    samples: MessageSamples, test_fraction: float = 0.3, ridge: float = 1e-3, seed: int | None = 0
) -> dict[str, float]:
    """
    Where one sender's messages come from: the held-out R² (mean over message dims, split by episode as in
    :func:`signalling_probe`) of a ridge regression to its message from its inbox, from its own observation, and
    from both. A message that relays what its sender heard scores high from the inbox and low from the observation;
    one about the sender's own state the other way round.

    :param samples: one sender's steps (:func:`collect_messages`)
    :param test_fraction: share of the episodes held out
    :param ridge: penalty per train sample on the standardised inputs
    :param seed: seed of the split
    :return: ``{"inbox": R², "observation": R², "both": R²}`` (NaN where every held-out message dim is constant)
    """
    train_episodes, test_episodes = split_by_episode(samples.episodes, test_fraction, np.random.default_rng(seed))
    train, test = np.isin(samples.episodes, train_episodes), np.isin(samples.episodes, test_episodes)
    inputs = {
        "inbox": samples.inboxes,
        "observation": samples.observations,
        "both": np.hstack([samples.observations, samples.inboxes]),
    }
    y = samples.messages
    return {name: _mean(_ridge_r2(x[train], y[train], x[test], y[test], ridge)) for name, x in inputs.items()}
