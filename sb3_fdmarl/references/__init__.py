"""
Centralized references: CommNet and IC3Net, the paper's communication baselines.

**These are not fully decentralized.** One network acts for every agent, reads every agent's observation and reward
and backpropagates through the messages: the opposite of what the rest of :mod:`sb3_fdmarl` guarantees. They are
here so that a decentralized team can be judged beside the centralized methods; nothing outside this subpackage
imports it (``tests/test_import_layout.py``), and the privacy tests exempt these modules and nothing else.
"""

from sb3_fdmarl.references.comm_network import CommNetwork
from sb3_fdmarl.references.evaluation import evaluate_reference
from sb3_fdmarl.references.trainer import CentralizedCommTrainer, CommNet, IC3Net

__all__ = ["CentralizedCommTrainer", "CommNet", "CommNetwork", "IC3Net", "evaluate_reference"]
