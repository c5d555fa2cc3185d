"""
Cleanup, the sequential social dilemma: ``rules`` holds what the per-copy env (``v0``) and its native batched
stepping (``batched``) share. The versioned module ``sb3_fdmarl.envs.cleanup_v0`` re-exports the env.
"""
