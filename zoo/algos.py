"""
The zoo's algos: one name per method, each with its own ``hyperparams/<algo>.yml``.

Which method a team's settings train is decided by :func:`method_of`, so an entry or a ``-params`` override that would
turn one algo into another's method is an error that names the algo it would be (:func:`check_method`).
"""

from dataclasses import dataclass
from typing import Any

from zoo.utils import ZooError


@dataclass(frozen=True)
class Algo:
    """
    One of the zoo's methods.

    :param title: what it trains, in a few words (``--help``, ``--list``, the demo's table)
    :param channel: whether its agents send messages (entries may hold ``comm_dim`` and the comm keys)
    :param influence: whether its entries set ``influence_coef`` and ``influence_target`` (without: 0)
    """

    title: str
    channel: bool
    influence: bool


ALGO_CATALOGUE: dict[str, Algo] = {
    "fdmarl": Algo("the paper's FD-MARL: messages trained on env reward + influence on partners' next messages", True, True),
    "fdmarl_noinf": Algo("the paper's architecture, messages trained on the env reward only", True, False),
    "fdmarl_grounded": Algo("grounded channel: each message autoencodes its sender's observation", True, False),
    "fdmarl_grounded_influence": Algo(
        "grounded channel + messages trained on their influence on what partners do", True, True
    ),
    "ia2c": Algo("independent A2C learners, no channel", False, False),
}
ALGOS = tuple(ALGO_CATALOGUE)


def method_of(comm_dim: int, influence_coef: Any, agent_kwargs: dict[str, Any]) -> str | None:
    """
    The algo whose method these team settings train, or ``None`` for a combination that none of them names.

    - ``ia2c``: no channel (``comm_dim`` 0);
    - ``fdmarl_grounded``: the message autoencoder (``message_autoencoder_coef`` > 0) and no message policy gradient
      (``comm_coef`` 0);
    - ``fdmarl_grounded_influence``: the autoencoder, a message policy gradient and an action influence
      (``influence_target="action"``) with a weight that is not a constant 0;
    - ``fdmarl`` / ``fdmarl_noinf``: no autoencoder, a message policy gradient, the message influence of eq. (2)
      with a weight that is (``fdmarl``) or is not (``fdmarl_noinf``) there.

    :param comm_dim: the team's message length
    :param influence_coef: its influence weight (a number or a schedule; a schedule counts as non-zero)
    :param agent_kwargs: the ``CommA2C`` arguments, with the library's defaults where absent
    """
    if comm_dim == 0:
        return "ia2c"
    grounded = agent_kwargs.get("message_autoencoder_coef", 0.0) > 0
    policy_gradient = agent_kwargs.get("comm_coef", 1.0) > 0
    influence = callable(influence_coef) or influence_coef > 0
    target = agent_kwargs.get("influence_target", "message")
    if grounded and not policy_gradient:
        return "fdmarl_grounded"
    if grounded and influence and target == "action":
        return "fdmarl_grounded_influence"
    if not grounded and policy_gradient and target == "message":
        return "fdmarl" if influence else "fdmarl_noinf"
    return None


def check_method(algo: str, comm_dim: int, influence_coef: Any, agent_kwargs: dict[str, Any], source: str) -> None:
    """
    Raise a ``ZooError`` unless the settings train ``algo``'s method (:func:`method_of`).

    :param source: where the settings come from, for the message
    """
    method = method_of(comm_dim, influence_coef, agent_kwargs)
    if method == algo:
        return
    settings = {
        key: agent_kwargs[key] for key in ("comm_coef", "message_autoencoder_coef", "influence_target") if key in agent_kwargs
    }
    described = ", ".join(f"{key} {value!r}" for key, value in {"comm_dim": comm_dim, **settings}.items())
    instead = f"the {method} method (use --algo {method})" if method else "a combination no algo names"
    raise ZooError(f"{source}: {described} is {instead}, not {algo}: {ALGO_CATALOGUE[algo].title}")
