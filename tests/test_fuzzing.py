"""Fuzzed inputs (hypothesis): each bad value gets a one-line error that names it, never a deep trace or a silently
wrong run. Inputs: YAML hyperparameter entries and ``-params`` strings, env kwargs, messages and observations."""

import argparse
import inspect
import math
import os

import numpy as np
import pytest
from helpers import counting_team
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sb3_fdmarl import FDMARL
from sb3_fdmarl.envs import make
from sb3_fdmarl.envs.registry import SHIPPED_IDS
from zoo.hyperparams import allowed_keys, team_arguments, validate
from zoo.utils import StoreDict, ZooError, parse_value

FUZZ = settings(
    max_examples=int(os.environ.get("SB3_FDMARL_FUZZ_EXAMPLES", 60)),
    deadline=None,
    derandomize=not os.environ.get("SB3_FDMARL_FUZZ_EXAMPLES"),  # CI: the same examples every run
    suppress_health_check=[HealthCheck.too_slow],
)

SCALARS = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
    st.sampled_from(["lin_7e-4", "lin_x", "MlpCommPolicy", "tanh", "easy", "human", "potential", "1e-3"]),
)
VALUES = st.recursive(
    SCALARS,
    lambda inner: st.one_of(st.lists(inner, max_size=3), st.dictionaries(st.text(max_size=6), inner, max_size=3)),
    max_leaves=6,
)


def _one_line_naming(error: BaseException, *names: str) -> None:
    message = str(error)
    assert "\n" not in message.strip(), message
    assert any(name in message or repr(name) in message for name in names), f"{message!r} names none of {names}"


@FUZZ
@given(algo=st.sampled_from(["fdmarl", "ia2c"]), data=st.data())
def test_hyperparameter_entries(algo, data):
    keys = sorted(allowed_keys(algo))
    entry = data.draw(st.dictionaries(st.one_of(st.sampled_from(keys), st.text(max_size=10)), VALUES, max_size=4))
    try:
        validate(entry, algo, "fuzzed entry")
    except ZooError as error:
        _one_line_naming(error, *map(str, entry))
        return
    hyperparams = {"n_timesteps": 1000, **entry}
    try:
        team_arguments(hyperparams, algo)
    except ZooError as error:
        _one_line_naming(error, *map(str, hyperparams))


@FUZZ
@given(text=st.text(max_size=30))
def test_params_values(text):
    try:
        value = parse_value(text)
    except ZooError as error:
        _one_line_naming(error, repr(text), "cannot parse")
        return
    assert not (isinstance(value, float) and math.isnan(value) and "nan" not in text.lower())


@FUZZ
@given(pairs=st.lists(st.text(max_size=12).filter(lambda pair: not pair.startswith("-")), min_size=1, max_size=3))
def test_params_pairs(pairs):
    parser = argparse.ArgumentParser(exit_on_error=False)
    parser.add_argument("-params", nargs="+", action=StoreDict, default={})
    try:
        parsed = parser.parse_args(["-params", *pairs]).params
    except argparse.ArgumentError as error:
        message = str(error)
        assert "\n" not in message.strip(), message
        named = [
            repr(pair) in message or (f"{pair.partition(':')[0]}:" in message and repr(pair.partition(":")[2]) in message)
            for pair in pairs
        ]
        assert any(named), f"{message!r} names none of {pairs}"
        return
    assert set(parsed) == {pair.partition(":")[0] for pair in pairs}


OWN_ENV_IDS = [env_id for env_id in SHIPPED_IDS if not env_id.startswith("simple_") and not env_id.endswith("32x32")]


def _env_parameters(env_id: str) -> list[str]:
    env = make(env_id)
    factory = type(env.unwrapped) if hasattr(env, "unwrapped") else type(env)
    return [name for name in inspect.signature(factory.__init__).parameters if name not in ("self", "kwargs")]


@pytest.mark.parametrize("env_id", OWN_ENV_IDS)
def test_env_kwargs(env_id):
    names = _env_parameters(env_id) + ["not_a_kwarg"]

    @FUZZ
    @given(name=st.sampled_from(names), value=VALUES)
    def check(name, value):
        try:
            env = make(env_id, **{name: value})
            observations, _ = env.reset(seed=0)
        except (ValueError, TypeError) as error:
            _one_line_naming(error, name)
            return
        for agent_id, observation in observations.items():  # accepted: the env runs and keeps to its spaces
            assert env.observation_space(agent_id).contains(observation), (name, value, agent_id)
        for _ in range(3):
            if not env.agents:
                break
            observations, *_ = env.step({agent_id: env.action_space(agent_id).sample() for agent_id in env.agents})

    check()


BAD_NUMBERS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).filter(lambda x: not -1 <= x <= 1),
    st.sampled_from([math.nan, math.inf, -math.inf]),
)


@pytest.fixture(scope="module")
def team() -> FDMARL:
    return counting_team()


def _observation(team: FDMARL) -> np.ndarray:
    return np.zeros(team.envs[0].observation_space(team.possible_agents[0]).shape, np.float32)


@FUZZ
@given(data=st.data())
def test_bad_inbox_messages_are_refused(team, data):
    sender = data.draw(st.sampled_from(team.possible_agents))
    kind = data.draw(st.sampled_from(["value", "shape", "dtype"]))
    message = np.zeros(team.comm_dim)
    if kind == "value":
        message[data.draw(st.integers(0, team.comm_dim - 1))] = data.draw(BAD_NUMBERS)
    elif kind == "shape":
        shape = data.draw(st.lists(st.integers(0, 3), max_size=3).filter(lambda s: tuple(s) != (team.comm_dim,)))
        message = np.zeros(shape)
    else:
        message = np.array(data.draw(st.lists(st.text(max_size=2), min_size=team.comm_dim, max_size=team.comm_dim)))
    observations = {agent_id: _observation(team) for agent_id in team.possible_agents}
    with pytest.raises(ValueError) as error:
        team.predict(observations, {sender: message})
    _one_line_naming(error.value, repr(sender))


@FUZZ
@given(data=st.data())
def test_bad_observations_are_refused(team, data):
    agent_id = data.draw(st.sampled_from(team.possible_agents))
    kind = data.draw(st.sampled_from(["value", "shape", "dtype"]))
    observation = _observation(team)
    if kind == "value":
        observation[0] = data.draw(st.sampled_from([math.nan, math.inf, -math.inf]))
    elif kind == "shape":
        expected = observation.shape
        observation = np.zeros(data.draw(st.lists(st.integers(0, 3), max_size=3).filter(lambda s: tuple(s) != expected)))
    else:
        observation = np.array([data.draw(st.one_of(st.text(max_size=2), st.complex_numbers(min_magnitude=1)))])
    observations = {other: _observation(team) for other in team.possible_agents}
    observations[agent_id] = observation
    with pytest.raises(ValueError) as error:
        team.predict(observations, None)
    _one_line_naming(error.value, repr(agent_id))


def test_valid_inputs_still_act(team):
    observations = {agent_id: _observation(team) for agent_id in team.possible_agents}
    inbox = {agent_id: np.full(team.comm_dim, 0.5) for agent_id in team.possible_agents}
    actions, messages = team.predict(observations, inbox)
    assert set(actions) == set(team.possible_agents)
    assert all(np.all(np.abs(message) <= 1) for message in messages.values())
