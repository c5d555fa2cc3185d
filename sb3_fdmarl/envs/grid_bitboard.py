"""grid_meet's bitboard reachability: re-exports :mod:`sb3_fdmarl.envs.grid_meet.bitboard`."""

from sb3_fdmarl.envs.grid_meet.bitboard import cell_bit, meeting_time, reachable, spread, to_bits, to_cells

__all__ = ["cell_bit", "meeting_time", "reachable", "spread", "to_bits", "to_cells"]
