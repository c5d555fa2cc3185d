"""sb3_fdmarl: fully decentralized multi-agent communication (FD-MARL) on Stable-Baselines3."""

from sb3_fdmarl.buffers import CommRolloutBuffer
from sb3_fdmarl.callbacks import InfluenceRewardCallback
from sb3_fdmarl.comm_a2c import CommA2C
from sb3_fdmarl.evaluation import channel_values, evaluate_team
from sb3_fdmarl.lstm_policy import LstmCommPolicy
from sb3_fdmarl.moc import ModelOfOtherCommunication
from sb3_fdmarl.policies import CommActorCriticPolicy, MlpCommPolicy
from sb3_fdmarl.router import MessageRouter
from sb3_fdmarl.team import FDMARL
from sb3_fdmarl.version import __version__

__all__ = [
    "__version__",
    "CommA2C",
    "CommActorCriticPolicy",
    "CommRolloutBuffer",
    "FDMARL",
    "InfluenceRewardCallback",
    "LstmCommPolicy",
    "MessageRouter",
    "MlpCommPolicy",
    "ModelOfOtherCommunication",
    "channel_values",
    "evaluate_team",
]
