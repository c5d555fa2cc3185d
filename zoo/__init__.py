"""
rl-zoo style tooling for sb3_fdmarl: train, evaluate and tune FD-MARL teams from YAML hyperparameters.

Run ``python -m zoo.train --help`` and ``python -m zoo.enjoy --help``; see ``zoo/README.md``.
"""
