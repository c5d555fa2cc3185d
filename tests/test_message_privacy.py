"""Differentially private messages: the Gaussian mechanism inside the sender and its accountant."""

import json
import math

import numpy as np
import pytest
import torch as th
from scipy import optimize, stats
from toy_envs import ReferentialGame

from sb3_fdmarl import FDMARL
from sb3_fdmarl.message_privacy import (
    GaussianMessageMechanism,
    MessagePrivacy,
    gaussian_epsilon,
    gaussian_mu,
    information_bound_bits,
    received_message,
    total_variation_bound,
)

TINY = dict(policy_kwargs=dict(net_arch=[16]), agent_kwargs=dict(n_steps=5))


def closed_form_epsilon(noise_multiplier: float, n: int, delta: float) -> float:
    """Balle and Wang (2018), Theorem 8, for the mu-GDP of n composed Gaussian mechanisms (mu = sqrt(n) / sigma)."""
    mu = math.sqrt(n) / noise_multiplier

    def excess(epsilon: float) -> float:
        return stats.norm.cdf(-epsilon / mu + mu / 2) - math.exp(epsilon) * stats.norm.cdf(-epsilon / mu - mu / 2) - delta

    return optimize.brentq(excess, 0.0, 500.0)


@pytest.mark.parametrize("noise_multiplier, n", [(1.0, 1), (2.0, 20), (4.0, 100), (10.0, 2000)])
def test_the_accountant_matches_the_closed_form_composition(noise_multiplier, n):
    assert gaussian_epsilon(noise_multiplier, n, 1e-5) == pytest.approx(
        closed_form_epsilon(noise_multiplier, n, 1e-5), rel=1e-3
    )


def test_the_accountant_matches_dp_accountings_own_composition():
    import dp_accounting
    from dp_accounting.pld.pld_privacy_accountant import PLDAccountant

    accountant = PLDAccountant()
    accountant.compose(dp_accounting.SelfComposedDpEvent(dp_accounting.GaussianDpEvent(2.0), 20))
    assert gaussian_epsilon(2.0, 20, 1e-5) == pytest.approx(accountant.get_epsilon(1e-5), rel=1e-3)


def test_mu_inverts_epsilon_and_bounds_the_information_of_n_messages():
    noise_multiplier, n = 2.0, 20
    epsilon = gaussian_epsilon(noise_multiplier, n, 1e-5)
    assert gaussian_mu(epsilon, 1e-5) == pytest.approx(math.sqrt(n) / noise_multiplier, rel=1e-4)
    assert information_bound_bits(epsilon, 1e-5) == pytest.approx(n / (2 * noise_multiplier**2) / math.log(2), rel=1e-3)


def test_epsilon_grows_with_messages_and_falls_with_noise():
    by_count = [gaussian_epsilon(2.0, n, 1e-5) for n in (0, 1, 5, 20, 100)]
    assert by_count[0] == 0.0 and all(a < b for a, b in zip(by_count[:-1], by_count[1:], strict=True))
    assert gaussian_epsilon(4.0, 20, 1e-5) < gaussian_epsilon(2.0, 20, 1e-5) < gaussian_epsilon(2.0, 20, 1e-7)


def test_clipping_bounds_every_norm_and_keeps_short_messages():
    mechanism = GaussianMessageMechanism(MessagePrivacy(1.0, clip=0.5), comm_dim=4)
    messages = np.random.default_rng(0).uniform(-1, 1, (1000, 4))
    clipped = mechanism.clipped(messages)
    assert np.linalg.norm(clipped, axis=1).max() <= 0.5 + 1e-9
    short = np.linalg.norm(messages, axis=1) <= 0.5
    assert short.any() and np.allclose(clipped[short], messages[short])
    long = ~short
    assert np.allclose(clipped[long] / np.linalg.norm(clipped[long], axis=1, keepdims=True),
                       messages[long] / np.linalg.norm(messages[long], axis=1, keepdims=True))  # fmt: skip


def test_the_noise_has_the_stated_std_and_messages_stay_in_range():
    mechanism = GaussianMessageMechanism(MessagePrivacy(0.05, clip=1.0), comm_dim=8, seed=0)
    assert mechanism.noise_std == pytest.approx(0.1)  # noise_multiplier * 2 * clip
    released = mechanism.release(np.zeros((5000, 8)))
    assert released.std() == pytest.approx(0.1, rel=0.03) and mechanism.messages_sent == 5000
    loud = GaussianMessageMechanism(MessagePrivacy(5.0), comm_dim=8, seed=0).release(np.zeros((100, 8)))
    assert np.abs(loud).max() <= 1.0


def test_episode_counts_keep_the_most_any_episode_had():
    mechanism = GaussianMessageMechanism(MessagePrivacy(1.0), comm_dim=2)
    for sent, ended in (([1, 1, 0], [0, 0, 0]), ([1, 1, 1], [1, 0, 0]), ([1, 1, 1], [0, 1, 1])):
        mechanism.count_episode_messages(np.array(sent, dtype=bool))
        mechanism.end_episodes(np.array(ended, dtype=bool))
    assert mechanism.most_in_an_episode == 3  # copy 1's episode: three messages; copy 0's had two, copy 2's one
    assert mechanism.epsilon_per_episode() == pytest.approx(gaussian_epsilon(1.0, 3, 1e-5))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(message_noise_multiplier=-1.0), "message_noise_multiplier must be >= 0"),
        (dict(message_noise_multiplier=1.0, message_delta=0.0), "message_delta must be in"),
        (dict(message_noise_multiplier=1.0, message_clip=0.0), "message_clip must be a number > 0"),
        (dict(message_noise_multiplier=1.0, message_clip=3.0), r"exceeds sqrt\(comm_dim\)"),
        (dict(message_noise_multiplier=float("nan")), "must be a finite number"),
    ],
)
def test_bad_settings_are_named(kwargs, match):
    with pytest.raises(ValueError, match=match):
        FDMARL("MlpCommPolicy", ReferentialGame, comm_dim=4, **{**TINY, "agent_kwargs": {**TINY["agent_kwargs"], **kwargs}})


def private_team(noise_multiplier: float, **kwargs) -> FDMARL:
    agent_kwargs = dict(n_steps=5, message_noise_multiplier=noise_multiplier, message_clip=1.0, **kwargs)
    return FDMARL("MlpCommPolicy", ReferentialGame, n_envs=4, comm_dim=4, seed=0, policy_kwargs=dict(net_arch=[16]),
                  agent_kwargs=agent_kwargs)  # fmt: skip


def test_a_receivers_inbox_never_holds_the_clean_message():
    team = private_team(0.3)
    clean, posted = [], []
    decide, post_all = team.engine.decide, team.router.post_all

    def recording_decide(inputs, *args, **kwargs):
        decisions = decide(inputs, *args, **kwargs)
        clean.append({agent_id: decision.sent.copy() for agent_id, decision in decisions.items()})
        return decisions

    def recording_post_all(senders, messages, sent):
        posted.append(dict(zip(senders, np.array(messages), strict=True)))
        post_all(senders, messages, sent)

    team.engine.decide, team.router.post_all = recording_decide, recording_post_all
    team.learn(200)
    assert len(clean) == len(posted) == 50
    mechanism = team.agents["speaker"].message_mechanism
    noise = [posted[t][agent] - mechanism.clipped(clean[t][agent]) for t in range(50) for agent in posted[t]]
    assert all(not np.allclose(posted[t][agent], clean[t][agent], atol=1e-3) for t in range(50) for agent in posted[t])
    assert np.std(np.concatenate(noise)) == pytest.approx(0.6 * 0.75, rel=0.35)  # 2 * 0.3 * clip, shrunk by [-1, 1]
    for agent in team.agents.values():
        assert agent.message_mechanism.messages_sent == 200  # one message per env copy and step
        assert 1 <= agent.message_mechanism.most_in_an_episode <= 2  # the referential game lasts two steps


@pytest.mark.parametrize("noise_multiplier", [0.0, 0.3])
def test_predicted_messages_leave_the_agent_through_its_mechanism(noise_multiplier):
    team = private_team(noise_multiplier)
    observations = {agent_id: team.envs[0].observation_space(agent_id).sample() for agent_id in team.possible_agents}
    first, second = (team.predict(observations, deterministic=True, episode_start=True)[1] for _ in range(2))
    same = np.allclose(first["speaker"], second["speaker"])
    assert same == (noise_multiplier == 0.0)  # deterministic messages vary only by the mechanism's noise


def test_without_noise_every_parameter_is_todays():
    def trained(**kwargs) -> list[th.Tensor]:
        team = FDMARL("MlpCommPolicy", ReferentialGame, n_envs=4, comm_dim=4, seed=0, policy_kwargs=dict(net_arch=[16]),
                      agent_kwargs=dict(n_steps=5, **kwargs))  # fmt: skip
        team.learn(400)
        return [p.detach().clone() for agent in team.agents.values() for p in agent.policy.parameters()]

    today, off, noised = trained(), trained(message_noise_multiplier=0.0), trained(message_noise_multiplier=0.5)
    assert all(th.equal(a, b) for a, b in zip(today, off, strict=True))
    assert not all(th.equal(a, b) for a, b in zip(today, noised, strict=True))


def test_the_saved_team_keeps_its_counts_and_reports_its_epsilons(tmp_path):
    team = private_team(1.0)
    team.learn(200)
    team.save(tmp_path / "team")
    manifest = (tmp_path / "team" / "manifest.json").read_text()
    loaded = FDMARL.load(tmp_path / "team", ReferentialGame)
    for agent_id, agent in loaded.agents.items():
        mechanism = agent.message_mechanism
        assert mechanism.messages_sent == team.agents[agent_id].message_mechanism.messages_sent == 200
        assert mechanism.most_in_an_episode == team.agents[agent_id].message_mechanism.most_in_an_episode
        assert mechanism.epsilon_lifetime() == pytest.approx(gaussian_epsilon(1.0, 200, 1e-5))
    privacy = json.loads(manifest)["message_privacy"]
    assert set(privacy) == {"speaker", "listener"}
    assert privacy["speaker"]["epsilon_lifetime"] == pytest.approx(gaussian_epsilon(1.0, 200, 1e-5))
    assert privacy["speaker"]["noise_std"] == pytest.approx(2.0)


def test_a_loaded_sender_never_reuses_the_noise_of_its_earlier_messages(tmp_path):
    team = private_team(1.0)
    team.save(tmp_path / "new")  # nothing sent yet: the seeded stream, reproducible
    team.learn(200)
    team.save(tmp_path / "sent")
    fresh = [FDMARL.load(tmp_path / "new", ReferentialGame).agents["speaker"].message_mechanism for _ in range(2)]
    resumed = [FDMARL.load(tmp_path / "sent", ReferentialGame).agents["speaker"].message_mechanism for _ in range(2)]
    message = np.zeros((1, 4))
    assert np.array_equal(fresh[0].release(message), fresh[1].release(message))  # same seed, nothing released yet
    first = private_team(1.0).agents["speaker"].message_mechanism.release(message)  # what the run's first message got
    noises = [mechanism.release(message) for mechanism in resumed]
    assert not np.array_equal(noises[0], noises[1]) and not any(np.array_equal(noise, first) for noise in noises)


def test_the_received_message_is_the_mechanisms_release_with_a_gradient():
    messages = th.tensor([[0.9, 0.9, 0.0, 0.0], [0.1, 0.0, 0.0, 0.0]], requires_grad=True)
    assert received_message(messages) is messages  # no channel: the identity
    clipped = received_message(messages, clip=0.5, noise_std=1e-9)
    assert th.linalg.norm(clipped, dim=-1).detach().numpy() == pytest.approx([0.5, 0.1], abs=1e-6)
    th.manual_seed(0)
    many = received_message(th.zeros(20_000, 4), clip=1.0, noise_std=0.3)
    assert many.std().item() == pytest.approx(0.3, rel=0.05) and many.abs().max() <= 1.0
    received_message(messages, clip=1.0, noise_std=0.3).sum().backward()
    assert messages.grad is not None and messages.grad.abs().sum() > 0
    stacked = th.tanh(th.randn(2, 3, 4)).requires_grad_()  # a stacked group: one agent without a channel, one with
    channel = th.tensor([[math.inf, 0.0], [1.0, 0.3]]).view(2, 2, 1, 1)
    received_message(stacked, channel[:, 0], channel[:, 1]).sum().backward()
    assert th.isfinite(stacked.grad).all() and th.allclose(stacked.grad[0], th.ones(3, 4))  # the first: the identity


def test_a_bad_decoder_input_is_named():
    with pytest.raises(ValueError, match=r"message_decoder_input must be one of \('sent', 'received'\), got 'noisy'"):
        private_team(1.0, message_decoder_input="noisy")


@pytest.mark.parametrize("engine", ["loop", "stacked"])
def test_the_decoder_hears_the_received_message_only_when_asked(engine, monkeypatch):
    import sb3_fdmarl.policies
    import sb3_fdmarl.team.stacked_losses

    heard = []

    def recording(messages, clip=math.inf, noise_std=0.0):
        heard.append((float(th.as_tensor(clip).max()), float(th.as_tensor(noise_std).max())))
        return received_message(messages, clip, noise_std)

    monkeypatch.setattr(sb3_fdmarl.policies, "received_message", recording)
    monkeypatch.setattr(sb3_fdmarl.team.stacked_losses, "received_message", recording)

    def trained(noise_multiplier: float, **kwargs) -> list[th.Tensor]:
        heard.clear()
        agent_kwargs = dict(n_steps=5, message_noise_multiplier=noise_multiplier, message_clip=1.0,
                            message_autoencoder_coef=1.0, **kwargs)  # fmt: skip
        team = FDMARL("MlpCommPolicy", ReferentialGame, n_envs=4, comm_dim=4, seed=0, engine=engine,
                      policy_kwargs=dict(net_arch=[16]), agent_kwargs=agent_kwargs)  # fmt: skip
        team.learn(200)
        return [p.detach().clone() for agent in team.agents.values() for p in agent.policy.parameters()]

    def equal(a: list[th.Tensor], b: list[th.Tensor]) -> bool:
        return all(th.equal(x, y) for x, y in zip(a, b, strict=True))

    assert equal(trained(0.0), trained(0.0, message_decoder_input="received"))  # no noise: the same channel
    assert all(noise_std == 0.0 for _, noise_std in heard)
    sent = trained(0.5)
    assert all(noise_std == 0.0 for _, noise_std in heard)
    received = trained(0.5, message_decoder_input="received")
    assert heard and all(channel == (1.0, 1.0) for channel in heard)  # clip 1, noise std 0.5 * 2 * clip
    assert not equal(sent, received)


@pytest.mark.parametrize("noise_multiplier", [0.5, 2.236, 6.0])
def test_one_message_tells_a_binary_fact_no_better_than_the_total_variation_bound(noise_multiplier):
    mechanism = GaussianMessageMechanism(MessagePrivacy(noise_multiplier, clip=1.0), comm_dim=2, seed=0)
    n = 40_000
    opposite = np.repeat([[1.0, 0.0], [-1.0, 0.0]], n, axis=0)  # the two messages farthest apart
    guesses = mechanism.release(opposite)[:, 0] < 0  # the optimal test: which side of the midpoint
    accuracy = np.mean(guesses == np.repeat([False, True], n))
    assert accuracy == pytest.approx((1 + total_variation_bound(noise_multiplier)) / 2, abs=0.01)
