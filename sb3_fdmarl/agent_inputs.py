"""The keys of an agent's Dict input and the checks of its space and message length."""

from gymnasium import spaces

from sb3_fdmarl.argument_checks import is_integer

OBS_KEY = "obs"
INBOX_KEY = "inbox"
ACTION_MASK_KEY = "action_mask"
"""Input key of an agent whose env reports ``infos[agent]["action_mask"]`` (1 = available); not a feature."""


def check_comm_dim(comm_dim: object) -> int:
    """``comm_dim`` as an int, or a ``ValueError`` unless it is an integer >= 0 (0 means no channel)."""
    if not is_integer(comm_dim) or comm_dim < 0:
        raise ValueError(f"comm_dim must be an integer >= 0 (0 means no channel), got {comm_dim!r}")
    return int(comm_dim)


def check_agent_observation_space(observation_space: spaces.Space, comm_dim: int) -> int:
    """
    Check that ``observation_space`` is an agent input space and return the number of other agents.

    :param observation_space: ``Dict(obs=<env space>[, inbox=Box(..., (n_others * comm_dim,))])``
    :param comm_dim: message length
    :return: number of message slots in the inbox
    """
    if not isinstance(observation_space, spaces.Dict) or OBS_KEY not in observation_space.spaces:
        raise ValueError(
            f"Comm policies need a Dict observation space with key {OBS_KEY!r} (and {INBOX_KEY!r} when comm_dim > 0), "
            f"got {observation_space}"
        )
    comm_dim = check_comm_dim(comm_dim)
    inbox_space = observation_space.spaces.get(INBOX_KEY)
    if comm_dim == 0:
        return 0
    if not isinstance(inbox_space, spaces.Box) or inbox_space.shape[-1] % comm_dim != 0:
        raise ValueError(
            f"with comm_dim={comm_dim} the {INBOX_KEY!r} key must be a Box whose last dimension is a multiple of "
            f"comm_dim, got {inbox_space}"
        )
    return inbox_space.shape[-1] // comm_dim


def check_action_mask_space(observation_space: spaces.Dict, action_space: spaces.Space) -> None:
    """Raise a ``ValueError`` unless an ``action_mask`` input, if any, has one entry per action of a Discrete space."""
    mask_space = observation_space.spaces.get(ACTION_MASK_KEY)
    if mask_space is not None and not (
        isinstance(action_space, spaces.Discrete) and mask_space.shape == (int(action_space.n),)
    ):
        raise ValueError(
            f"an {ACTION_MASK_KEY!r} input needs a Discrete action space with one mask entry per action, got "
            f"{mask_space} for {action_space}"
        )
