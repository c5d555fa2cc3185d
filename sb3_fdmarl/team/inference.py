"""Acting with a trained team, in one env or several side by side: each agent's own policy on its own observation and inbox."""

from collections.abc import Mapping, Sequence
from typing import Any, Protocol

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from sb3_fdmarl.agent_inputs import ACTION_MASK_KEY, INBOX_KEY, OBS_KEY
from sb3_fdmarl.comm_a2c import CommA2C
from sb3_fdmarl.envs.batched import check_agent_ids, env_action
from sb3_fdmarl.input_window import InputWindow
from sb3_fdmarl.router import MessageRouter
from sb3_fdmarl.team.ray_engine import RayEngine


class ActingTeam(Protocol):
    """What :class:`TeamPredictor` needs of a team (``FDMARL`` has it)."""

    agents: dict[str, CommA2C]
    possible_agents: list[str]
    comm_dim: int
    window: int
    envs: list[ParallelEnv]
    masked_actions: dict[str, int]

    def agent_spaces(self, agent_id: str, window: int | None = None) -> tuple[spaces.Dict, spaces.Space]: ...

    def agent_observations(self, agent_id: str, observations: np.ndarray) -> np.ndarray: ...


def _checked_array(value: Any, space: spaces.Space, what: str, call: str = "predict()") -> np.ndarray:
    """``value`` as an array, or a one-line ``ValueError`` when it does not fit the Box ``space`` (dtype kind, shape,
    finite values)."""
    array = np.asarray(value)
    if not isinstance(space, spaces.Box):
        return array
    if not (np.issubdtype(array.dtype, np.number) or array.dtype == np.bool_) or np.iscomplexobj(array):
        raise ValueError(f"{call}: the {what} has dtype {array.dtype}; expected numbers for {space}")
    if array.shape != space.shape:
        raise ValueError(f"{call}: the {what} has shape {array.shape}; expected {space.shape} ({space}), one step")
    if np.issubdtype(array.dtype, np.floating) and not np.isfinite(array).all():
        raise ValueError(f"{call}: the {what} holds NaN or inf at indices {np.flatnonzero(~np.isfinite(array)).tolist()}")
    return array


def _checked_message(message: np.ndarray, sender: str, call: str = "predict()", copy: str = "") -> np.ndarray:
    """``message`` unchanged, or a one-line ``ValueError`` when a value lies outside [-1, 1], where every sent
    message lies (the senders' squashed outputs)."""
    outside = np.flatnonzero(np.abs(message) > 1.0)
    if outside.size:
        raise ValueError(
            f"{call}: the inbox message from {sender!r}{copy} has values outside [-1, 1] at indices {outside.tolist()} "
            f"(largest {float(np.abs(message).max()):.3g}): pass the messages the team sent, which lie in [-1, 1]"
        )
    return message


def _checked_rows(values: list[Any], space: spaces.Space, what: str, copies: list[int]) -> np.ndarray:
    """The values of env copies ``copies`` stacked, checked as :func:`_checked_array` checks one (one vectorised test;
    on failure the error names the first bad copy)."""
    arrays = [np.asarray(value) for value in values]
    if isinstance(space, spaces.Box) and not _fit_box(arrays, space):
        for index, array in zip(copies, arrays, strict=True):
            _checked_array(array, space, f"{what} in env copy {index}", "predict_batch()")  # the first bad one raises
    return np.stack(arrays)


def _fit_box(arrays: list[np.ndarray], space: spaces.Box) -> bool:
    if any(array.shape != space.shape for array in arrays):
        return False
    stacked = np.stack(arrays)
    if not (np.issubdtype(stacked.dtype, np.number) or stacked.dtype == np.bool_) or np.iscomplexobj(stacked):
        return False
    return not np.issubdtype(stacked.dtype, np.floating) or bool(np.isfinite(stacked).all())


def _checked_mask(mask: Any, n_actions: int, agent_id: str, where: str) -> np.ndarray:
    array = np.asarray(mask)
    if array.shape != (n_actions,) or not (np.issubdtype(array.dtype, np.number) or array.dtype == np.bool_):
        raise ValueError(f"{where} the action mask of {agent_id!r} must be {n_actions} numbers, got {array!r}")
    if not (array > 0).any():
        raise ValueError(f"{where} the action mask of {agent_id!r} allows no action: {array!r}")
    return (array > 0).astype(np.float32)


class TeamPredictor:
    """
    ``FDMARL.predict``: routes the given inbox, keeps each agent's window of past inputs (windowed-LSTM trunks)
    across calls, and asks every present agent's own policy.

    :param team: the team whose agents act
    """

    def __init__(self, team: ActingTeam):
        self.team = team
        self.windows: dict[str, InputWindow] = {}
        self.copy_windows: dict[str, InputWindow] = {}  # predict_batch's, one row per env copy

    def predict(
        self,
        observations: dict[str, np.ndarray],
        inbox: dict[str, np.ndarray] | None,
        deterministic: bool,
        episode_start: bool,
        action_masks: dict[str, np.ndarray] | None = None,
    ) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        team = self.team
        masks = self._checked_call(observations, inbox, action_masks, "predict()")
        observations = {
            agent_id: _checked_array(observation, team.envs[0].observation_space(agent_id), f"observation of {agent_id!r}")
            for agent_id, observation in observations.items()
        }
        router = MessageRouter(team.possible_agents, team.comm_dim, 1)
        message_space = spaces.Box(-1.0, 1.0, (team.comm_dim,), dtype=np.float32)
        for sender, received in (inbox or {}).items():
            sent = _checked_message(_checked_array(received, message_space, f"inbox message from {sender!r}"), sender)
            router.post(sender, sent.reshape(1, -1), np.array([True]))
        if episode_start:
            self.windows = {}
        for absent in set(self.windows) - set(observations):  # a returning agent starts a new life
            del self.windows[absent]
        actions: dict[str, Any] = {}
        messages: dict[str, np.ndarray] = {}
        for agent_id, observation in observations.items():
            inputs = self._inputs(agent_id, np.asarray(observation)[None], router.inbox(agent_id), masks.get(agent_id))
            if team.window > 1:
                if agent_id not in self.windows:
                    self.windows[agent_id] = InputWindow(team.agent_spaces(agent_id, window=1)[0], team.window, 1)
                inputs = self.windows[agent_id].push(inputs, np.zeros(1))
            agent_actions, agent_messages = self._act(agent_id, inputs, deterministic)
            actions[agent_id] = agent_actions[0]
            if agent_messages is not None:
                messages[agent_id] = agent_messages[0]
        return actions, messages

    def predict_batch(
        self,
        observations: Sequence[dict[str, np.ndarray]],
        inboxes: Sequence[dict[str, np.ndarray] | None] | None,
        deterministic: bool,
        action_masks: Sequence[dict[str, np.ndarray] | None] | None = None,
        episode_starts: Sequence[bool] | None = None,
    ) -> tuple[list[dict[str, Any]], list[dict[str, np.ndarray]]]:
        """
        :meth:`predict` for several env copies at once: one policy call per agent over the copies it acts in. For
        windowed policies each copy keeps its own windows, as :meth:`predict` keeps one env's: emptied at an
        episode start and for an agent that did not act in that copy at the previous call.
        """
        team = self.team
        if team.window > 1 and episode_starts is None:
            raise ValueError(
                f"predict_batch(): this team's policies see {team.window} steps; give episode_starts (True where an "
                "env's episode starts) so that every env copy keeps its own windows"
            )
        for name, values in (("observations", observations), ("inboxes", inboxes), ("action_masks", action_masks)):
            if values is not None and (
                isinstance(values, Mapping) or not all(v is None or isinstance(v, Mapping) for v in values)
            ):
                raise ValueError(f"predict_batch() {name} must be a list with one dict per env copy, got {values!r:.200}")
        n_copies = len(observations)
        inboxes = [None] * n_copies if inboxes is None else list(inboxes)
        action_masks = [None] * n_copies if action_masks is None else list(action_masks)
        starts = np.zeros(n_copies, dtype=bool) if episode_starts is None else np.asarray(episode_starts, dtype=bool)
        if len(inboxes) != n_copies or len(action_masks) != n_copies or starts.shape != (n_copies,):
            raise ValueError(
                f"predict_batch() got {n_copies} observation dicts, {len(inboxes)} inboxes, {len(action_masks)} "
                f"action-mask dicts and {starts.size} episode starts; give one of each per env copy"
            )
        masks = [
            self._checked_call(copy_observations, inbox, copy_masks, "predict_batch()", f" of env copy {index}")
            for index, (copy_observations, inbox, copy_masks) in enumerate(
                zip(observations, inboxes, action_masks, strict=True)
            )
        ]
        router = MessageRouter(team.possible_agents, team.comm_dim, n_copies)
        if team.comm_dim > 0:
            self._post_inboxes(router, inboxes)
        actions: list[dict[str, Any]] = [{} for _ in range(n_copies)]
        messages: list[dict[str, np.ndarray]] = [{} for _ in range(n_copies)]
        for agent_id in team.possible_agents:
            copies = [index for index, copy_observations in enumerate(observations) if agent_id in copy_observations]
            if not copies:
                self.copy_windows.pop(agent_id, None)
                continue
            stacked = _checked_rows(
                [observations[index][agent_id] for index in copies],
                team.envs[0].observation_space(agent_id),
                f"observation of {agent_id!r}",
                copies,
            )
            agent_masks = np.stack([masks[index][agent_id] for index in copies]) if agent_id in masks[copies[0]] else None
            inputs = self._inputs(agent_id, stacked, router.inbox(agent_id)[copies], agent_masks)
            if team.window > 1:
                inputs = self._copy_window(agent_id, inputs, copies, starts)
            agent_actions, agent_messages = self._act(agent_id, inputs, deterministic)
            for row, index in enumerate(copies):
                actions[index][agent_id] = agent_actions[row]
                if agent_messages is not None:
                    messages[index][agent_id] = agent_messages[row]
        return actions, messages

    def _copy_window(
        self, agent_id: str, inputs: dict[str, np.ndarray], copies: list[int], starts: np.ndarray
    ) -> dict[str, np.ndarray]:
        """The agent's windows in the env copies ``copies`` after pushing ``inputs`` (its rows there)."""
        n_copies = len(starts)
        window = self.copy_windows.get(agent_id)
        if window is None or window.n_envs != n_copies:
            space = self.team.agent_spaces(agent_id, window=1)[0]
            window = self.copy_windows[agent_id] = InputWindow(space, self.team.window, n_copies)
        full = {}
        for key, rows in inputs.items():
            if key != ACTION_MASK_KEY:
                full[key] = np.zeros((n_copies, *rows.shape[1:]), dtype=rows.dtype)
                full[key][copies] = rows
        windows = window.push(full, starts)
        absent = np.ones(n_copies, dtype=bool)
        absent[copies] = False
        window.clear(absent)  # an agent that does not act in a copy starts a new window there when it returns
        windowed = {key: value[copies] for key, value in windows.items()}
        if ACTION_MASK_KEY in inputs:
            windowed[ACTION_MASK_KEY] = inputs[ACTION_MASK_KEY]
        return windowed

    def _post_inboxes(self, router: MessageRouter, inboxes: Sequence[dict[str, np.ndarray] | None]) -> None:
        """Post every copy's inbox ``{sender: message}`` into ``router``'s rows, checked."""
        team = self.team
        message_space = spaces.Box(-1.0, 1.0, (team.comm_dim,), dtype=np.float32)
        senders = [agent_id for agent_id in team.possible_agents if any(agent_id in (inbox or {}) for inbox in inboxes)]
        posted = np.zeros((len(senders), router.n_envs, team.comm_dim), dtype=np.float32)
        sent = np.zeros((len(senders), router.n_envs), dtype=bool)
        for slot, sender in enumerate(senders):
            copies = [index for index, inbox in enumerate(inboxes) if sender in (inbox or {})]
            received = [inboxes[index][sender] for index in copies]  # type: ignore[index]
            rows = _checked_rows(received, message_space, f"inbox message from {sender!r}", copies)
            for index, row in zip(copies, rows, strict=True):
                _checked_message(row, sender, "predict_batch()", f" in env copy {index}")
            posted[slot, copies] = rows
            sent[slot, copies] = True
        router.post_all(senders, posted, sent)

    def _inputs(
        self, agent_id: str, observations: np.ndarray, inbox: np.ndarray, masks: np.ndarray | None
    ) -> dict[str, np.ndarray]:
        """One agent's policy input for a batch of env observations, its inbox rows and its action masks."""
        team = self.team
        inputs: dict[str, np.ndarray] = {OBS_KEY: team.agent_observations(agent_id, observations)}
        if team.comm_dim > 0:
            inputs[INBOX_KEY] = inbox
        if masks is not None:
            inputs[ACTION_MASK_KEY] = masks.reshape(len(observations), -1)
        return inputs

    def _act(self, agent_id: str, inputs: dict[str, np.ndarray], deterministic: bool) -> tuple[list[Any], np.ndarray | None]:
        """The agent's env actions (one per row) and messages for a batch of its inputs."""
        agent = self.team.agents[agent_id]
        actions, messages = agent.policy.predict_with_message(inputs, deterministic=deterministic)
        if messages is not None:  # as they leave the agent: through its own mechanism (private messages), if any
            messages = agent.outgoing_messages(messages)
        return [env_action(agent.action_space, action) for action in actions], messages

    def _checked_call(
        self,
        observations: dict[str, Any],
        inbox: dict[str, Any] | None,
        action_masks: dict[str, Any] | None,
        call: str,
        copy: str = "",
    ) -> dict[str, np.ndarray]:
        """Check the agent ids of one env's inputs to ``call`` (``copy`` names the env copy); its checked action masks."""
        team = self.team
        for name, value in (("observations", observations), ("inbox", inbox), ("action_masks", action_masks)):
            if not isinstance(value, Mapping) and (value is not None or name == "observations"):
                raise ValueError(f"{call} {name}{copy} must be a dict {{agent_id: array}}, got {type(value).__name__}")
        masks = self._checked_masks(observations, action_masks or {}, f"{call}{copy}:")
        check_agent_ids(observations, team.possible_agents, f"{call} observations{copy}", from_env=False)
        check_agent_ids(inbox or {}, team.possible_agents, f"{call} inbox{copy}", from_env=False)
        if inbox and team.comm_dim == 0:
            raise ValueError(f"{call} inbox{copy} given for agents {sorted(inbox)}, but the team has no channel (comm_dim=0)")
        return masks

    def _checked_masks(self, observations: dict[str, Any], action_masks: dict[str, Any], where: str) -> dict[str, np.ndarray]:
        """The action masks of the acting agents that have one (each required), checked."""
        masked = self.team.masked_actions
        unknown = sorted(set(action_masks) - set(masked))
        if unknown:
            raise ValueError(f"{where} action masks given for {unknown}, whose env reports none (masked: {sorted(masked)})")
        missing = sorted(agent_id for agent_id in observations if agent_id in masked and agent_id not in action_masks)
        if missing:
            raise ValueError(
                f"{where} agents {missing} act with action masks: pass action_masks={{agent: infos[agent]['action_mask']}}"
            )
        return {
            agent_id: _checked_mask(action_masks[agent_id], masked[agent_id], agent_id, where)
            for agent_id in observations
            if agent_id in masked
        }


class TeamPrediction:
    """``FDMARL.predict`` and ``predict_batch``: a team's actions and messages outside training."""

    _predictor: TeamPredictor
    engine: Any

    def predict(
        self,
        observations: dict[str, np.ndarray],
        inbox: dict[str, np.ndarray] | None = None,
        deterministic: bool = False,
        episode_start: bool = False,
        action_masks: dict[str, np.ndarray] | None = None,
    ) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """
        Actions and messages of the agents present in ``observations`` (one env, not batched).

        :param observations: ``{agent_id: observation}`` of the agents that act now
        :param inbox: ``{sender_id: message}`` sent at the previous step (missing senders count as silent);
            ``None`` at the first step of an episode
        :param deterministic: use the modes of the action and message distributions
        :param episode_start: True at the first step of an episode (empties LSTM windows)
        :param action_masks: ``{agent_id: infos[agent_id]["action_mask"]}``, required for every acting agent whose
            env reports masks (only available actions are chosen)
        :return: ``({agent_id: env action}, {agent_id: message to deliver at the next step})``
        """
        self._check_local("predict")
        return self._predictor.predict(observations, inbox, deterministic, episode_start, action_masks)

    def predict_batch(
        self,
        observations: Sequence[dict[str, np.ndarray]],
        inboxes: Sequence[dict[str, np.ndarray] | None] | None = None,
        deterministic: bool = False,
        action_masks: Sequence[dict[str, np.ndarray] | None] | None = None,
        episode_starts: Sequence[bool] | None = None,
    ) -> tuple[list[dict[str, Any]], list[dict[str, np.ndarray]]]:
        """
        :meth:`predict` for several independent envs at once (one policy call per agent over the envs it acts in),
        each env copy with its own windows for windowed policies. Deterministic actions and messages are those of
        :meth:`predict` env by env, up to float rounding; sampled ones come from another order of draws.

        :param observations: per env, ``{agent_id: observation}`` of the agents that act now
        :param inboxes: per env, ``{sender_id: message}`` sent there at the previous step (``None`` at an
            episode's first step); ``None``: no env has an inbox
        :param deterministic: use the modes of the action and message distributions
        :param action_masks: per env, ``{agent_id: infos[agent_id]["action_mask"]}`` (required where the env
            reports masks)
        :param episode_starts: per env, True at the first step of an episode; required for windowed policies
            (``LstmCommPolicy``), whose windows are then kept per env copy across calls (pass the same envs in
            the same order every call, ``{}`` for an env where nobody acts)
        :return: per env, ``({agent_id: env action}, {agent_id: message to deliver at its next step})``
        """
        self._check_local("predict_batch")
        return self._predictor.predict_batch(observations, inboxes, deterministic, action_masks, episode_starts)

    def _check_local(self, method: str) -> None:
        if isinstance(self.engine, RayEngine):
            raise ValueError(
                f"{method} needs the agents in this process, but on engine='ray' each agent's parameters stay in its own "
                "actor: save the team (team.save(path)) and load it on a local engine (FDMARL.load(path, env_fn))"
            )
