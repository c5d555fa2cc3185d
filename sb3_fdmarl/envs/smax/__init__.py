"""
SMAC scenarios through JaxMARL's SMAX: ``core`` holds the jitted functions that the per-copy env (``v0``) and its
batched stepping (``batched``) share. The versioned module ``sb3_fdmarl.envs.smax_v0`` re-exports the env. Importing
this package needs no jax; its modules need the optional extra ``smax``.
"""
