"""Traffic Junction's layouts and routes: re-exports :mod:`sb3_fdmarl.envs.traffic_junction.layouts`."""

from sb3_fdmarl.envs.traffic_junction.layouts import (
    EAST,
    LAYOUTS,
    LEFT,
    NORTH,
    RIGHT,
    SOUTH,
    STRAIGHT,
    TURNS,
    WEST,
    Layout,
    build_routes,
)

__all__ = ["EAST", "LAYOUTS", "LEFT", "NORTH", "RIGHT", "SOUTH", "STRAIGHT", "TURNS", "WEST", "Layout", "build_routes"]
