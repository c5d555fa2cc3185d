"""
grid_meet, the federated grid-world meeting task: ``rules`` (and ``bitboard``) hold what the per-copy envs (``v0``,
``v1``, ``v2``) and their native batched stepping (``batched``) share. The versioned modules
``sb3_fdmarl.envs.grid_meet_v0``, ``grid_meet_v1`` and ``grid_meet_v2`` re-export the envs.
"""
