"""
Traffic Junction, the CommNet / IC3Net task: ``layouts`` and ``rules`` hold what the per-copy envs (``v0``, ``v1``)
and their native batched stepping (``batched``) share. The versioned modules ``sb3_fdmarl.envs.traffic_junction_v0``
and ``sb3_fdmarl.envs.traffic_junction_v1`` re-export the envs.
"""
