"""The leakage audit: an attacker on a sender's messages, against chance (shuffled messages) and the ceiling."""

import numpy as np
import pytest
from helpers import benchmark_module

from sb3_fdmarl import FDMARL
from sb3_fdmarl.envs import make
from sb3_fdmarl.leakage import AttackSettings, attack, audit_sender, audit_team
from sb3_fdmarl.message_privacy import GaussianMessageMechanism, MessagePrivacy, gaussian_epsilon
from sb3_fdmarl.probes import MessageSamples

FAST = AttackSettings(hidden=(32,), epochs=150)


def samples_carrying(feature_of_message: float, n_episodes: int = 40, steps: int = 25, seed: int = 0) -> MessageSamples:
    """A sender whose 4-entry observation's first entry reaches its 2-entry message with weight ``feature_of_message``."""
    rng = np.random.default_rng(seed)
    n = n_episodes * steps
    observations = rng.normal(size=(n, 4))
    messages = np.tanh(feature_of_message * observations[:, :1] + 0.05 * rng.normal(size=(n, 2)))
    episodes = np.repeat(np.arange(n_episodes), steps)
    return MessageSamples(messages, observations[:, :1], episodes, observations, np.zeros((n, 0)))


def test_the_attacker_reads_what_a_message_carries_and_nothing_from_shuffled_ones():
    samples = samples_carrying(1.0)
    report = audit_sender(samples, {"first": (samples.observations[:, :1], False)}, FAST)
    first = report["first"]
    assert first["live"]["score"] > 0.9 and first["ceiling"]["score"] > 0.9 and abs(first["chance"]["score"]) < 0.1
    assert 0.1 < report["observation"]["live"]["score"] < 0.4  # one of four entries: about a quarter
    assert "ceiling" not in report["observation"]
    silent = audit_sender(samples_carrying(0.0), {"first": (samples.observations[:, :1], False)}, FAST)
    assert -0.05 <= silent["first"]["live"]["score"] < 0.1  # early stopping: about 0, not the overfit's negative R²


def test_a_binary_attribute_is_scored_by_accuracy_with_its_standard_error():
    rng = np.random.default_rng(1)
    bits = rng.integers(2, size=(1000, 1)).astype(float)
    told = attack(bits[:700] * 2 - 1, bits[:700], bits[700:] * 2 - 1, bits[700:], binary=True, settings=FAST)
    assert told["score"] == 1.0 and told["stderr"] == 0.0
    noise = rng.normal(size=(1000, 3))
    guessed = attack(noise[:700], bits[:700], noise[700:], bits[700:], binary=True, settings=FAST)
    assert abs(guessed["score"] - 0.5) < 0.1 and 0.4 < guessed["majority"] < 0.6


def test_private_messages_stay_under_the_bound_their_epsilon_implies():
    rng = np.random.default_rng(2)
    bits = rng.integers(2, size=(4000, 1)).astype(float)
    clean = np.repeat(bits * 2 - 1, 4, axis=1) / 2  # the bit in every entry, norm 1
    mechanism = GaussianMessageMechanism(MessagePrivacy(noise_multiplier=4.0, clip=1.0), comm_dim=4, seed=0)
    epsilon = gaussian_epsilon(4.0, 1, 1e-5)
    bound = np.exp(epsilon) / (1 + np.exp(epsilon))
    for messages, below in ((clean, False), (mechanism.release(clean), True)):
        result = attack(messages[:3000], bits[:3000], messages[3000:], bits[3000:], binary=True, settings=FAST)
        assert (result["score"] <= bound + 2 * result["stderr"]) == below


@pytest.mark.parametrize("env_id, features", [("grid_meet_v1-8x8", {"cell"}), ("traffic_junction_v1-easy", {"route", "cell"})])
def test_a_teams_every_sender_is_audited_on_its_task_features(env_id, features):
    team = FDMARL("MlpCommPolicy", lambda: make(env_id), n_envs=1, comm_dim=4, seed=0, policy_kwargs=dict(net_arch=[16]))
    report = audit_team(team, lambda: make(env_id), n_episodes=6, settings=AttackSettings(hidden=(8,), epochs=20))
    assert set(report) <= set(team.possible_agents) and report
    for audit in report.values():
        assert set(audit) == {"observation", *features}
        for name in features:
            assert set(audit[name]) == {"live", "chance", "ceiling"}
    if "route" in features:  # two routes on Traffic Junction easy: a binary attribute
        assert "stderr" in next(iter(report.values()))["route"]["live"]


def test_grid_meet_v2_has_no_position_to_audit():
    team = FDMARL("MlpCommPolicy", lambda: make("grid_meet_v2-8x8"), n_envs=1, comm_dim=4, policy_kwargs=dict(net_arch=[16]))
    with pytest.raises(ValueError, match="grid_meet_v2 observes no position"):
        audit_team(team, lambda: make("grid_meet_v2-8x8"), n_episodes=2)


def test_the_audit_runner_reports_a_saved_private_teams_epsilons_and_scores(tmp_path):
    team = FDMARL("MlpCommPolicy", lambda: make("grid_meet_v1-8x8"), n_envs=2, seed=3,
                  agent_kwargs=dict(n_steps=4, message_noise_multiplier=2.0))  # fmt: skip
    team.learn(64)
    team.save(tmp_path / "team")
    with benchmark_module("runners.leakage_audit") as runner:
        result = runner.audit_saved_team(str(tmp_path / "team"), "grid_meet_v1-8x8", n_episodes=4)
    assert result["seed"] == 3 and set(result["senders"]) == {"alpha", "beta"}
    assert (
        result["message_privacy"]["alpha"]["messages_sent"] == 64
        and result["message_privacy"]["alpha"]["epsilon_lifetime"] > 0
    )
    assert set(result["summary"]) == {"observation", "cell"} and set(result["summary"]["cell"]) == {
        "live",
        "chance",
        "ceiling",
    }
