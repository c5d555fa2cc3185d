"""
Agent files whose policy layout a later default changed, loaded with the layout they were saved with.

``LstmCommPolicy`` shared one LSTM between actor and critic until its default became
``share_features_extractor=False``. SB3 keeps that flag in ``policy_kwargs`` only when it was passed, so a file
saved with the old default would be rebuilt with two LSTMs, and its optimizer state (one LSTM's parameters) would
not load. Such a file is recognised by its weights: a shared extractor is one module saved under both the actor's
and the critic's names, so the two hold identical tensors, which two separately initialised LSTMs never do.
"""

import io
import warnings
import zipfile
from typing import IO, Any

import torch as th

SHARED_LSTM_FLAG = "share_features_extractor"
ACTOR_LSTM_PREFIX = "pi_features_extractor.lstm."
CRITIC_PREFIX = "vf_features_extractor."


def rewind(path: str | IO[bytes]) -> None:
    """Seek a file object back to its start after reading it (paths need nothing)."""
    if isinstance(path, io.IOBase):
        path.seek(0)


def saved_with_shared_lstm(path: str | IO[bytes]) -> bool:
    """
    Whether the agent file at ``path`` holds an LSTM features extractor shared by its actor and critic.

    :param path: (the path of) an SB3 agent zip; a file object is rewound afterwards
    """
    with zipfile.ZipFile(path) as archive:
        if "policy.pth" not in archive.namelist():
            return False
        state_dict = th.load(io.BytesIO(archive.read("policy.pth")), map_location="cpu", weights_only=True)
    rewind(path)
    actor = {key[len("pi_") :]: value for key, value in state_dict.items() if key.startswith("pi_features_extractor.")}
    if not any(key.startswith(ACTOR_LSTM_PREFIX) for key in state_dict):
        return False
    critic = {key[len("vf_") :]: value for key, value in state_dict.items() if key.startswith(CRITIC_PREFIX)}
    return actor.keys() == critic.keys() and all(th.equal(actor[key], critic[key]) for key in actor)


def legacy_policy_kwargs(path: str | IO[bytes], policy_kwargs: dict[str, Any]) -> dict[str, Any] | None:
    """
    The ``policy_kwargs`` that rebuild a shared-LSTM file (:func:`saved_with_shared_lstm`) saved before the default
    changed, or ``None`` when its saved ones already store the flag.

    :param path: (the path of) the SB3 agent zip, named in the warning
    :param policy_kwargs: the file's ``policy_kwargs`` as they will be loaded
    """
    if SHARED_LSTM_FLAG in policy_kwargs:
        return None
    warnings.warn(
        f"{path if isinstance(path, str) else 'this agent file'} was saved when LstmCommPolicy shared one LSTM between "
        "actor and critic (the default before share_features_extractor=False): it is loaded with the shared LSTM it "
        "was trained with",
        stacklevel=3,
    )
    return {**policy_kwargs, SHARED_LSTM_FLAG: True}
