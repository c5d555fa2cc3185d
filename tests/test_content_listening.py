"""Positive listening against a shuffled inbox: pays for acting on what partners say, not on their presence."""

import pytest
import torch as th
from helpers import assert_no_gradient_on_other_agents, collect_rollout, first_agent_rollout
from test_stacked_engine import make_team, traffic_junction_env

from sb3_fdmarl import FDMARL
from sb3_fdmarl.agent_inputs import INBOX_KEY
from sb3_fdmarl.learning_aids import shuffled_inbox

CONTENT_LISTENING = dict(positive_listening_coef=0.2, listening_counterfactual="shuffle")


def slots_of(inbox: th.Tensor, comm_dim: int) -> th.Tensor:
    return inbox.unflatten(-1, (-1, comm_dim))


def test_the_shuffled_inbox_keeps_presence_and_each_slots_messages():
    th.manual_seed(0)
    comm_dim, n_slots, batch = 3, 4, 60
    inbox = th.randn(2, batch, n_slots, comm_dim)
    heard = th.rand(2, batch, n_slots) < 0.6
    inbox = (inbox * heard.unsqueeze(-1)).flatten(-2)
    shuffled = shuffled_inbox(inbox, comm_dim)
    before, after = slots_of(inbox, comm_dim), slots_of(shuffled, comm_dim)
    assert th.equal((after != 0).any(-1), heard)  # presence kept, silent slots stay zero
    for lead in range(2):
        for slot in range(n_slots):
            sent, received = before[lead, heard[lead, :, slot], slot], after[lead, heard[lead, :, slot], slot]
            # the same messages of the same slot, in another order
            assert th.equal(sent[sent[:, 0].argsort()], received[received[:, 0].argsort()])
            assert not th.equal(sent, received)


def test_the_shuffle_draws_only_from_the_steps_that_count():
    comm_dim, batch = 2, 40
    inbox = th.arange(1, batch + 1, dtype=th.float32).repeat_interleave(comm_dim).reshape(batch, comm_dim)
    mask = (th.arange(batch) % 2).float()  # odd steps count
    shuffled = shuffled_inbox(inbox, comm_dim, mask)
    assert th.equal(shuffled[mask == 0], th.zeros(batch // 2, comm_dim))
    assert sorted(shuffled[mask == 1, 0].tolist()) == inbox[mask == 1, 0].tolist()


def test_content_listening_is_zero_when_every_message_says_the_same():
    team = make_team(traffic_junction_env, "loop", **CONTENT_LISTENING)
    agent, data = first_agent_rollout(team)
    inbox = data.observations[INBOX_KEY]
    same = th.where(inbox != 0, th.full_like(inbox, 0.5), inbox)  # presence as recorded, one message everywhere
    observations = dict(data.observations, **{INBOX_KEY: same})
    with th.no_grad():
        content, heard = agent.policy.listening(observations, "shuffle")
        presence, _ = agent.policy.listening(observations, "zero")
    assert heard.sum() > 10
    assert th.count_nonzero(content) == 0 and (presence[heard > 0] > 0).all()


@pytest.mark.parametrize("engine", ["loop", "stacked"])
def test_content_listening_is_trained_and_logged_beside_the_listening_diagnostic(engine):
    team = make_team(traffic_junction_env, engine, **CONTENT_LISTENING)
    collect_rollout(team)
    team.engine.train()
    for agent in team.agents.values():
        logged = agent.logger.name_to_value
        assert logged["train/content_listening"] > 0 and logged["train/listening"] > 0
        assert logged["train/content_listening"] != logged["train/listening"]


def test_the_loop_loss_subtracts_the_content_listening_term():
    team = make_team(traffic_junction_env, "loop")
    agent, data = first_agent_rollout(team)
    paper, paper_terms = agent.compute_loss(data)
    agent.positive_listening_coef, agent.listening_counterfactual = CONTENT_LISTENING.values()
    th.manual_seed(1)
    with_aid, terms = agent.compute_loss(data)
    assert "content_listening" in terms and "content_listening" not in paper_terms
    assert with_aid.item() == pytest.approx(paper.item() - 0.2 * terms["content_listening"], abs=1e-5)


def test_content_listening_has_zero_gradient_on_other_agents():
    team = make_team(traffic_junction_env, "stacked", **CONTENT_LISTENING)
    collect_rollout(team)
    (_, group), *_ = team.engine.groups
    losses, terms, _ = group.policy_losses()
    assert (terms["content_listening"] > 0).any()
    assert_no_gradient_on_other_agents(group, losses)


def test_an_unknown_listening_counterfactual_is_rejected():
    with pytest.raises(ValueError, match="unknown listening_counterfactual 'content'; allowed: \\('zero', 'shuffle'\\)"):
        FDMARL("MlpCommPolicy", traffic_junction_env, agent_kwargs=dict(listening_counterfactual="content"))
