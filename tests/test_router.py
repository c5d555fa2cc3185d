"""The message router: one-step delivery in slot order, posting several senders at once as one by one."""

import numpy as np
import pytest

from sb3_fdmarl.router import MessageRouter

AGENTS = ["a", "b", "c"]


def _posts(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    return rng.uniform(-1, 1, (3, 4, 2)).astype(np.float32), rng.random((3, 4)) < 0.7


def test_post_all_equals_posting_each_sender():
    messages, sent = _posts(np.random.default_rng(0))
    one_by_one, at_once = MessageRouter(AGENTS, 2, 4), MessageRouter(AGENTS, 2, 4)
    for k in (2, 0):
        one_by_one.post(AGENTS[k], messages[k], sent[k])
    at_once.post_all([AGENTS[2], AGENTS[0]], messages[[2, 0]], sent[[2, 0]])
    for agent_id in AGENTS:
        assert np.array_equal(one_by_one.inbox(agent_id), at_once.inbox(agent_id))
        assert np.array_equal(one_by_one.inbox_present(agent_id), at_once.inbox_present(agent_id))
    expected_b = np.concatenate([np.where(sent[k, :, None], messages[k], 0) for k in (0, 2)], axis=1)
    assert np.array_equal(at_once.inbox("b"), expected_b)  # a's slot, then c's; zero where the sender was absent
    assert not at_once.inbox_present("a")[:, 0].any()  # b never posted


@pytest.mark.parametrize("value, problem", [(np.nan, "non-finite"), (1.5, r"outside \[-1, 1\]")])
def test_a_bad_message_names_its_sender_and_copies(value, problem):
    messages, sent = _posts(np.random.default_rng(1))
    sent[:] = True
    messages[1, 3, 0] = value
    router = MessageRouter(AGENTS, 2, 4)
    with pytest.raises(ValueError, match=rf"agent 'b' sent .*{problem}.* in env copies \[3\]"):
        router.post_all(AGENTS, messages, sent)
    sent[1, 3] = False  # an absent sender's slot is zeroed, whatever it holds
    router.post_all(AGENTS, messages, sent)
    assert router.inbox("a")[3, :2].tolist() == [0.0, 0.0]
