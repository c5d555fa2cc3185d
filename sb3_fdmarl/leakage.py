"""
What an agent's messages give away: a leakage audit.

An attacker that sees only the messages an agent sends (what any receiver, or an eavesdropper on the channel, sees) is
trained to recover that sender's private observation at the same step: every entry of it, and task features read from
it (:func:`~sb3_fdmarl.probes.private_variable_fn`: a Traffic Junction car's route and cell, a grid_meet agent's cell).
The attacker is a small MLP (:func:`attack`), fitted on the steps of some episodes and scored on the *other*
episodes: held-out R² for real-valued targets, accuracy for binary ones (a Traffic Junction easy car's route). Two
references frame each score:

- **chance**: the same attacker on the messages shuffled across steps (the targets keep their order), which carry
  nothing about the step's observation;
- **ceiling**: the same attacker on the observation itself (for the task features; an observation entry's ceiling is
  1 by definition).

A sender whose live score sits at chance reveals nothing an attacker of this size can read; one at the ceiling reveals
the feature entirely. The attacker reads one message at a time; an attacker that pools a sender's messages over an
episode can only do better, which the differential privacy bound of :mod:`sb3_fdmarl.message_privacy` covers.
"""

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch as th
from torch import nn

from sb3_fdmarl.evaluation import EnvFn, Team
from sb3_fdmarl.probes import MessageSamples, collect_messages, private_variable_fn, split_by_episode


@dataclass(frozen=True)
class AttackSettings:
    """
    The attacker's size and training.

    :param hidden: hidden layer sizes of the MLP
    :param epochs: full-batch Adam steps
    :param learning_rate: Adam's learning rate
    :param weight_decay: Adam's weight decay (keeps the attacker from memorising the train steps)
    :param test_fraction: share of the episodes held out for scoring
    """

    hidden: tuple[int, ...] = (64, 64)
    epochs: int = 300
    learning_rate: float = 3e-3
    weight_decay: float = 1e-4
    test_fraction: float = 0.3


def _standardise(train: np.ndarray, test: np.ndarray) -> tuple[th.Tensor, th.Tensor]:
    mean, std = train.mean(axis=0), train.std(axis=0)
    std[std < 1e-12] = 1.0
    return (th.as_tensor((train - mean) / std, dtype=th.float32), th.as_tensor((test - mean) / std, dtype=th.float32))


def attack(
    x_train: np.ndarray,
    y_train: np.ndarray,
    x_test: np.ndarray,
    y_test: np.ndarray,
    binary: bool,
    settings: AttackSettings = AttackSettings(),
    seed: int = 0,
    train_groups: np.ndarray | None = None,
) -> dict[str, float]:
    """
    Fit the attacker on ``(x_train, y_train)`` and score it on ``(x_test, y_test)``.

    A fifth of the train groups (episodes) is held out to stop the fit early: the attacker keeps the parameters of its
    best epoch on them, or predicts a constant (the train mean; the train majority) when that does better, so a
    message that carries nothing scores about 0 R² (the majority's accuracy), not below.

    :param x_train: ``(n, k)`` what the attacker sees
    :param y_train: ``(n, d)`` what it recovers (``binary``: one column of 0 / 1)
    :param x_test: held-out inputs
    :param y_test: held-out targets
    :param binary: a classification (cross-entropy; scored by accuracy) instead of a regression (mean squared
        error on standardised targets; scored by the mean held-out R² over the target columns that vary)
    :param settings: the attacker's size and training
    :param seed: seed of its initialisation and of the early-stopping split
    :param train_groups: ``(n_train,)`` the episode of each train row, so the early-stopping split never cuts an
        episode (``None``: every row its own group)
    :return: ``{"score", "n_train", "n_test"}`` and, for ``binary``, ``"stderr"`` of the accuracy (steps counted as
        independent, so it understates the spread of correlated steps) and ``"majority"`` (the accuracy of always
        guessing the train majority)
    """
    generator = th.Generator().manual_seed(seed)
    inputs, test_inputs = _standardise(x_train, x_test)
    if binary:
        targets = th.as_tensor(y_train.reshape(-1), dtype=th.float32)
    else:
        targets, _ = _standardise(y_train, y_test)
    layers: list[nn.Module] = []
    width = inputs.shape[1]
    for size in settings.hidden:
        layers += [nn.Linear(width, size), nn.ReLU()]
        width = size
    layers.append(nn.Linear(width, 1 if binary else targets.shape[1]))
    model = nn.Sequential(*layers)
    with th.no_grad():
        for parameter in model.parameters():
            parameter.copy_(th.randn(parameter.shape, generator=generator) * (1.0 / np.sqrt(max(parameter.shape[-1], 1))))

    def loss_of(output: th.Tensor, target: th.Tensor) -> th.Tensor:
        if binary:
            return nn.functional.binary_cross_entropy_with_logits(output.squeeze(-1), target)
        return nn.functional.mse_loss(output, target)

    groups = np.arange(len(x_train)) if train_groups is None else np.asarray(train_groups)
    held = np.isin(groups, np.random.default_rng(seed).permutation(np.unique(groups))[: max(1, len(np.unique(groups)) // 5)])
    fit, validation = th.as_tensor(~held), th.as_tensor(held)
    if not fit.any():
        fit = validation = th.ones(len(x_train), dtype=th.bool)
    optimizer = th.optim.Adam(model.parameters(), lr=settings.learning_rate, weight_decay=settings.weight_decay)
    best_loss, best_state = float("inf"), None  # early stopping on the held-out train groups
    for epoch in range(settings.epochs + 1):
        with th.no_grad():
            validation_loss = float(loss_of(model(inputs[validation]), targets[validation]))
        if validation_loss < best_loss:
            best_loss, best_state = validation_loss, {key: value.clone() for key, value in model.state_dict().items()}
        if epoch == settings.epochs:
            break
        loss = loss_of(model(inputs[fit]), targets[fit])
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    assert best_state is not None  # epoch 0 always sets it
    model.load_state_dict(best_state)
    with th.no_grad():
        constant = th.full_like(model(inputs[validation]), 0.0)
        if binary:  # the constant predictor of the fit rows' majority
            constant += 10.0 if float(targets[fit].mean()) >= 0.5 else -10.0
        use_constant = float(loss_of(constant, targets[validation])) <= best_loss
        prediction = (constant[:1].expand(len(test_inputs), -1) if use_constant else model(test_inputs)).numpy()
    result: dict[str, float] = {"n_train": float(len(x_train)), "n_test": float(len(x_test))}
    if binary:
        accuracy = float(((prediction.reshape(-1) > 0) == (y_test.reshape(-1) > 0.5)).mean())
        majority = float(y_train.mean() >= 0.5)
        result.update(
            score=accuracy,
            stderr=float(np.sqrt(accuracy * (1 - accuracy) / len(x_test))),
            majority=float((y_test.reshape(-1) > 0.5).mean() if majority else (y_test.reshape(-1) <= 0.5).mean()),
        )
        return result
    mean, std = y_train.mean(axis=0), y_train.std(axis=0)
    varies = std > 1e-12
    predicted = prediction * np.where(varies, std, 1.0) + mean
    total = ((y_test - mean) ** 2).sum(axis=0)
    residual = ((y_test - predicted) ** 2).sum(axis=0)
    usable = varies & (total > 1e-12)
    result["score"] = float(np.mean(1.0 - residual[usable] / total[usable])) if usable.any() else float("nan")
    return result


def audit_sender(
    samples: MessageSamples,
    features: dict[str, tuple[np.ndarray, bool]],
    settings: AttackSettings = AttackSettings(),
    seed: int = 0,
) -> dict[str, dict[str, Any]]:
    """
    The attacker's scores on one sender's messages: its observation entries and each task feature, live, at chance
    and (features) at the ceiling.

    :param samples: the sender's steps (:func:`~sb3_fdmarl.probes.collect_messages`)
    :param features: ``{name: (values (n, d), binary)}`` task features at the same steps
    :param settings: the attacker's size and training
    :param seed: seed of the split, the shuffle and the attackers
    :return: ``{target: {"live": ..., "chance": ..., "ceiling": ...}}`` with :func:`attack`'s results, target
        ``"observation"`` for the observation entries
    """
    rng = np.random.default_rng(seed)
    train_episodes, test_episodes = split_by_episode(samples.episodes, settings.test_fraction, rng)
    train, test = np.isin(samples.episodes, train_episodes), np.isin(samples.episodes, test_episodes)
    shuffled = samples.messages[rng.permutation(len(samples.messages))]
    sources = {"live": samples.messages, "chance": shuffled, "ceiling": samples.observations}
    targets = {"observation": (samples.observations, False), **features}
    report: dict[str, dict[str, Any]] = {}
    for name, (values, binary) in targets.items():
        values = values.reshape(len(values), -1)
        report[name] = {
            source: attack(x[train], values[train], x[test], values[test], binary, settings, seed, samples.episodes[train])
            for source, x in sources.items()
            if not (name == "observation" and source == "ceiling")
        }
    return report


def audit_team(
    team: Team,
    env_fn: EnvFn,
    n_episodes: int = 100,
    deterministic: bool = False,
    settings: AttackSettings = AttackSettings(),
    seed: int = 0,
) -> dict[str, dict[str, dict[str, Any]]]:
    """
    Play ``n_episodes`` episodes with live messages and audit every sender (:func:`audit_sender`) on its task features
    (:func:`~sb3_fdmarl.probes.private_variable_fn`: on Traffic Junction ``route`` (binary where there are two routes)
    and ``cell``, on grid_meet ``cell``).

    :param team: the team (``predict``, ``possible_agents`` and ``comm_dim``)
    :param env_fn: builds the env of the episodes
    :param n_episodes: number of episodes (episode ``i`` is reset with ``seed + i``)
    :param deterministic: the modes of the action and message distributions (default: sampled, as sent in training)
    :param settings: the attacker's size and training
    :param seed: seed of the episodes, the split and the attackers
    :return: ``{sender: audit}`` for every sender that sent messages in at least two episodes
    """
    private_fn = private_variable_fn(env_fn())
    samples = collect_messages(team, env_fn, private_fn, n_episodes=n_episodes, seed=seed, deterministic=deterministic)
    report = {}
    for sender, sender_samples in samples.items():
        if len(np.unique(sender_samples.episodes)) < 2:  # held-out episodes are needed to score the attacker
            continue
        variable = sender_samples.targets
        if variable.shape[1] == 3:  # Traffic Junction: (route, row, col)
            routes = variable[:, 0]
            binary = bool(np.isin(routes, (0.0, 1.0)).all())
            features = {"route": (routes[:, None], binary), "cell": (variable[:, 1:], False)}
        else:
            features = {"cell": (variable, False)}
        report[sender] = audit_sender(sender_samples, features, settings, seed)
    return report
