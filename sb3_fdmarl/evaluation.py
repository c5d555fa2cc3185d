"""
Evaluation of a trained team on fresh episodes, and the causal tests of its channel.

:func:`evaluate_team` plays episodes with the team's policies. Its ``messages`` argument intervenes on the
channel (Lowe et al. 2019, "On the Pitfalls of Measuring Emergent Communication": to tell that a channel is
used, intervene on it rather than measure correlations):

- ``"live"``: every agent receives what the others sent at the previous step (the team's normal execution);
- ``"zero"``: every received message is replaced by zeros. Zero is also what an absent sender's slot holds,
  so this removes presence and content together;
- ``"shuffle"``: every message of a present sender is replaced by a message the *same sender* sent in
  *another episode*; absent senders' slots stay zero. Presence is kept and only the content is removed.

:func:`channel_values` runs the three on the same episodes and returns the **channel value** (live - zero)
and the **content value** (live - shuffle) of a metric.
"""

from collections.abc import Sequence
from typing import Any

import numpy as np

from sb3_fdmarl.argument_checks import check_seed, is_integer
from sb3_fdmarl.episode_player import BatchTeam, EnvFn, Inbox, Team, play_episodes

__all__ = [
    "DEFAULT_METRIC_KEYS",
    "MESSAGE_MODES",
    "BatchTeam",
    "EnvFn",
    "EpisodeGenerators",
    "Inbox",
    "MessageBank",
    "Team",
    "channel_values",
    "check_n_envs",
    "evaluate_team",
]

DEFAULT_METRIC_KEYS = ("success", "is_success", "trajectory_difference", "collective_return")
MESSAGE_MODES = ("live", "zero", "shuffle")


def _summary(values: Sequence[float]) -> dict[str, float]:
    array = np.asarray(values, dtype=np.float64)
    if array.size == 0:
        return {"mean": float("nan"), "std": float("nan"), "n": 0}
    return {"mean": float(array.mean()), "std": float(array.std()), "n": int(array.size)}


def _check_messages(messages: str) -> None:
    if messages not in MESSAGE_MODES:
        raise ValueError(f"messages={messages!r} is not a message mode; allowed: {', '.join(map(repr, MESSAGE_MODES))}")


class MessageBank:
    """
    The messages each sender sent, tagged by episode; draws a sender's message from an episode other than a given one.

    :param n_episodes: number of episodes whose messages the bank holds (tags ``0 .. n_episodes - 1``)
    """

    def __init__(self, n_episodes: int):
        self.n_episodes = n_episodes
        self._sent: dict[str, list[tuple[int, np.ndarray]]] = {}
        self._messages: dict[str, np.ndarray] = {}
        self._bounds: dict[str, np.ndarray] = {}

    def add(self, episode: int, sent: Inbox) -> None:
        """Record the messages ``{sender: message}`` sent at one step of ``episode``."""
        for sender, message in sent.items():
            self._sent.setdefault(sender, []).append((episode, np.asarray(message, dtype=np.float32).copy()))
        self._messages.clear()

    def _index(self, sender: str) -> None:
        entries = sorted(self._sent[sender], key=lambda entry: entry[0])  # stable: keeps the order within an episode
        self._messages[sender] = np.stack([message for _, message in entries])
        tags = np.array([episode for episode, _ in entries])
        self._bounds[sender] = np.searchsorted(tags, np.arange(self.n_episodes + 1))  # episode e: [b[e], b[e + 1])

    def draw(self, sender: str, episode: int, rng: np.random.Generator) -> np.ndarray | None:
        """
        A message ``sender`` sent in an episode other than ``episode``, uniformly over all such messages.

        :return: the message, or ``None`` when the sender sent nothing in any other episode
        """
        if sender not in self._sent:
            return None
        if sender not in self._messages:
            self._index(sender)
        messages, bounds = self._messages[sender], self._bounds[sender]
        low, high = int(bounds[episode]), int(bounds[episode + 1])
        n_other = len(messages) - (high - low)
        if n_other == 0:
            return None
        index = int(rng.integers(n_other))
        return messages[index if index < low else index + high - low]


class EpisodeGenerators:
    """
    One random generator per evaluation episode, spawned from one seed: an episode's draws do not depend on the
    order the episodes are played in.

    :param seed: the root seed (``None``: fresh entropy)
    """

    def __init__(self, seed: int | None):
        self._root = np.random.SeedSequence(seed)
        self._generators: dict[int, np.random.Generator] = {}

    def __call__(self, episode: int) -> np.random.Generator:
        """The generator of ``episode``."""
        if episode not in self._generators:
            sequence = np.random.SeedSequence(self._root.entropy, spawn_key=(episode,))
            self._generators[episode] = np.random.default_rng(sequence)
        return self._generators[episode]


def _episode_metrics(last_infos: dict[str, dict], metric_keys: Sequence[str]) -> dict[str, float]:
    metrics: dict[str, float] = {}
    for key in metric_keys:
        reported = [info[key] for info in last_infos.values() if key in info]
        if reported:
            metrics.setdefault("success" if key == "is_success" else key, float(reported[0]))
    return metrics


def _evaluate(
    team: Team,
    env_fn: EnvFn,
    seeds: list[int | None],
    deterministic: bool,
    metric_keys: Sequence[str],
    messages: str,
    draws: EpisodeGenerators,
    bank: MessageBank | None = None,
    record: MessageBank | None = None,
    n_envs: int = 1,
) -> dict[str, Any]:
    """Play ``seeds`` in one message mode; ``bank`` feeds ``"shuffle"``, ``record`` keeps the messages sent."""
    n_unshuffled = 0

    def deliver(sent: Inbox, episode: int) -> Inbox:
        nonlocal n_unshuffled
        if record is not None:
            record.add(episode, sent)
        if messages == "zero":
            return {sender: np.zeros_like(message) for sender, message in sent.items()}
        if messages == "live" or bank is None:
            return dict(sent)
        inbox = {}
        for sender, message in sent.items():
            drawn = bank.draw(sender, episode, draws(episode))
            n_unshuffled += drawn is None
            inbox[sender] = message if drawn is None else drawn.copy()
        return inbox

    agent_returns: dict[str, list[float]] = {agent_id: [] for agent_id in team.possible_agents}
    team_returns: list[float] = []
    lengths: list[int] = []
    metrics: dict[str, list[float]] = {}
    episodes: list[dict[str, Any]] = []
    for returns, length, last_infos in play_episodes(team, env_fn, seeds, deterministic, deliver, n_envs):
        for agent_id, value in returns.items():
            agent_returns[agent_id].append(value)
        team_returns.append(sum(returns.values()))
        lengths.append(length)
        episode_metrics = _episode_metrics(last_infos, metric_keys)
        for name, value in episode_metrics.items():
            metrics.setdefault(name, []).append(value)
        episodes.append(
            {"return": team_returns[-1], "length": length, "agent_returns": dict(returns), "metrics": episode_metrics}
        )
    result: dict[str, Any] = {
        "n_episodes": len(seeds),
        "messages": messages,
        "episode_return": _summary(team_returns),
        "agent_returns": {agent_id: _summary(values) for agent_id, values in agent_returns.items()},
        "episode_length": _summary(lengths),
        "metrics": {key: _summary(values) for key, values in metrics.items()},
        "episodes": episodes,
    }
    if messages == "shuffle":
        result["n_unshuffled"] = n_unshuffled
    return result


def check_n_envs(team: Team, n_envs: int) -> None:
    """
    Raise a one-line ``ValueError`` unless ``team`` can be evaluated on ``n_envs`` env copies side by side: a positive
    integer, and above 1 only for a team with ``predict_batch``.

    :param team: the team to evaluate
    :param n_envs: env copies, as given to :func:`evaluate_team`
    """
    if not is_integer(n_envs) or n_envs < 1:
        raise ValueError(f"n_envs must be an integer >= 1, got {n_envs!r}")
    if n_envs > 1 and not callable(getattr(team, "predict_batch", None)):
        raise ValueError(
            f"n_envs={n_envs} needs a team with predict_batch() (FDMARL has one); {type(team).__name__} has only "
            "predict(): use n_envs=1"
        )


def _seeds(n_episodes: int, seed: int | None) -> list[int | None]:
    if not is_integer(n_episodes) or n_episodes < 1:
        raise ValueError(f"n_episodes must be an integer >= 1, got {n_episodes!r}")
    check_seed(seed, maximum=None)  # episode i is reset with seed + i: any integer >= 0
    return [None if seed is None else int(seed) + episode for episode in range(int(n_episodes))]


def _shuffle_draws(seed: int | None, shuffle_seed: int | None) -> EpisodeGenerators:
    check_seed(shuffle_seed, name="shuffle_seed", maximum=None)
    return EpisodeGenerators(seed if shuffle_seed is None else shuffle_seed)


def evaluate_team(
    team: Team,
    env_fn: EnvFn,
    n_episodes: int = 10,
    deterministic: bool = True,
    seed: int | None = None,
    metric_keys: Sequence[str] = DEFAULT_METRIC_KEYS,
    messages: str = "live",
    shuffle_seed: int | None = None,
    n_envs: int = 1,
) -> dict[str, Any]:
    """
    Run ``n_episodes`` episodes with the team's policies and messages, on fresh envs (``n_envs`` of them).

    Episode metrics are read from the infos of each agent's last step: every key in ``metric_keys`` that
    an env reports there (for example ``success`` or ``trajectory_difference``) is averaged over the
    episodes that report it (``success`` and ``is_success`` both count as ``success``).

    ``messages`` intervenes on what the agents receive (what they send is their own in every mode):

    - ``"live"``: the messages sent at the previous step, unchanged;
    - ``"zero"``: every received message is replaced by zeros (what an absent sender's slot holds);
    - ``"shuffle"``: a first pass plays the same ``n_episodes`` episodes with live messages and keeps, per
      sender, every message it sent, tagged by episode. Then each message of a present sender is replaced by
      one drawn uniformly from the messages that sender sent in the *other* episodes of that pass (episode
      ``i`` never receives a message from live episode ``i``, so nothing of the current layout leaks back).
      Absent senders' slots stay zero: presence is kept, content is removed. Episode ``i``'s draws come from a
      generator of its own, spawned from ``shuffle_seed`` (default: ``seed``) and ``i``, so they are reproducible
      when a seed is given and the same for every ``n_envs``. A message whose sender sent nothing in any other
      episode is delivered unchanged (counted in ``"n_unshuffled"``), which can only underestimate what the content
      is worth. Needs ``n_episodes >= 2`` and plays twice as many episodes.

    A team without a channel (``comm_dim == 0``) sends no messages: the three modes give the same episodes.

    :param team: the trained team (only ``predict``, ``predict_batch`` for ``n_envs > 1``, ``possible_agents``,
        ``comm_dim`` and ``window`` are used)
    :param env_fn: builds an evaluation env (separate from the training copies; a new one at each call)
    :param n_episodes: number of episodes
    :param deterministic: use the modes of the action and message distributions
    :param seed: seed of the first reset (episode ``i`` is reset with ``seed + i``)
    :param metric_keys: info keys reported as episode metrics
    :param messages: ``"live"``, ``"zero"`` or ``"shuffle"``, see above
    :param shuffle_seed: seed of the draws of ``"shuffle"`` (default: ``seed``)
    :param n_envs: env copies that play the episodes side by side (``env_fn`` is called that many times), the team
        deciding for all of them in one ``predict_batch`` call per step (``FDMARL`` has it; windowed policies keep
        a window per copy). Episode ``i`` is still reset with ``seed + i``, results are listed in episode order and
        the shuffle draws of episode ``i`` are its own, so a deterministic evaluation equals that of ``n_envs=1``
        up to float rounding; sampled actions come in another order
    :return: ``{"episode_return": {"mean", "std", "n"}, "agent_returns": {agent: {...}},
        "episode_length": {...}, "metrics": {key: {...}}, "n_episodes": n, "messages": mode, "episodes": [per
        episode: {"return", "length", "agent_returns", "metrics"}]}``, and ``"n_unshuffled"`` for ``"shuffle"``
    """
    _check_messages(messages)
    check_n_envs(team, n_envs)
    seeds = _seeds(n_episodes, seed)
    draws = _shuffle_draws(seed, shuffle_seed)
    bank = None
    if messages == "shuffle" and team.comm_dim > 0:
        if n_episodes < 2:
            raise ValueError(f"messages='shuffle' draws from other episodes: n_episodes must be >= 2, got {n_episodes}")
        bank = MessageBank(n_episodes)
        _evaluate(team, env_fn, seeds, deterministic, metric_keys, "live", draws, record=bank, n_envs=n_envs)
    return _evaluate(team, env_fn, seeds, deterministic, metric_keys, messages, draws, bank=bank, n_envs=n_envs)


def _metric_value(result: dict[str, Any], metric: str) -> float:
    if metric == "episode_return":
        return result["episode_return"]["mean"]
    if metric not in result["metrics"]:
        available = ", ".join(map(repr, ["episode_return", *result["metrics"]]))
        raise ValueError(f"metric={metric!r} is not reported by this env's episodes; available: {available}")
    return result["metrics"][metric]["mean"]


def channel_values(
    team: Team,
    env_fn: EnvFn,
    n_episodes: int = 100,
    metric: str = "success",
    deterministic: bool = True,
    seed: int = 0,
    metric_keys: Sequence[str] = DEFAULT_METRIC_KEYS,
    shuffle_seed: int | None = None,
    n_envs: int = 1,
) -> dict[str, Any]:
    """
    How much a team's channel is worth: ``metric`` with live, zeroed and shuffled messages on the same episodes.

    The **channel value** is ``live - zero`` (what presence and content of the messages together bring) and the
    **content value** is ``live - shuffle`` (what the content brings once presence is kept); see
    :func:`evaluate_team` for the modes. The three evaluations reset episode ``i`` with ``seed + i``, so they
    compare the same layouts. A team without a channel (``comm_dim == 0``) is evaluated once: its zero and
    shuffle metrics are the live one and both values are 0.

    :param team: the trained team
    :param env_fn: builds the evaluation env
    :param n_episodes: episodes per mode (``>= 2``)
    :param metric: an episode metric the env reports (``"success"``, ...) or ``"episode_return"`` (team return)
    :param deterministic: use the modes of the action and message distributions
    :param seed: seed of the first episode of every mode
    :param metric_keys: info keys reported as episode metrics
    :param shuffle_seed: seed of the shuffle draws (default: ``seed``)
    :param n_envs: env copies that play each mode's episodes side by side (see :func:`evaluate_team`)
    :return: ``{"metric", "n_episodes", "live", "zero", "shuffle", "channel_value", "content_value",
        "evaluations": {mode: the result of evaluate_team}}``
    """
    if n_episodes < 2:
        raise ValueError(f"channel_values shuffles messages across episodes: n_episodes must be >= 2, got {n_episodes}")
    check_n_envs(team, n_envs)
    seeds = _seeds(n_episodes, seed)
    draws = _shuffle_draws(seed, shuffle_seed)
    bank = MessageBank(n_episodes)  # the live pass is also the shuffle's first pass (same episodes)
    evaluations = {
        "live": _evaluate(team, env_fn, seeds, deterministic, metric_keys, "live", draws, record=bank, n_envs=n_envs)
    }
    for mode in ("zero", "shuffle"):
        if team.comm_dim == 0:
            evaluations[mode] = evaluations["live"]
        else:
            evaluations[mode] = _evaluate(
                team, env_fn, seeds, deterministic, metric_keys, mode, draws, bank=bank, n_envs=n_envs
            )
    values = {mode: _metric_value(evaluation, metric) for mode, evaluation in evaluations.items()}
    return {
        "metric": metric,
        "n_episodes": n_episodes,
        **values,
        "channel_value": values["live"] - values["zero"],
        "content_value": values["live"] - values["shuffle"],
        "evaluations": evaluations,
    }
