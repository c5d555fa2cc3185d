"""
Grid reachability on bitboards: a set of cells of a ``rows x cols`` grid as one Python int (bit
``row * cols + col``), so that a breadth-first layer over the whole grid is a handful of shifts and masks.

grid_meet samples a layout at every reset (short episodes reset often); these replace cell-by-cell BFS there.
"""

from functools import cache

import numpy as np


@cache
def _masks(rows: int, cols: int) -> tuple[int, int, int]:
    """Every cell, every cell but the first column, every cell but the last column."""
    every = (1 << (rows * cols)) - 1
    first_column = sum(1 << (row * cols) for row in range(rows))
    return every, every & ~first_column, every & ~(first_column << (cols - 1))


def to_bits(cells: np.ndarray) -> int:
    """The boolean ``(rows, cols)`` array ``cells`` as a bitboard (``np.packbits`` needs a bool or integer array)."""
    return int.from_bytes(np.packbits(cells.ravel(), bitorder="little").tobytes(), "little")


def to_cells(bits: int, rows: int, cols: int) -> np.ndarray:
    """The bitboard ``bits`` as a boolean ``(rows, cols)`` array."""
    n_bytes = (rows * cols + 7) // 8
    unpacked = np.unpackbits(np.frombuffer(bits.to_bytes(n_bytes, "little"), dtype=np.uint8), bitorder="little")
    return unpacked[: rows * cols].astype(bool).reshape(rows, cols)


def cell_bit(cell: tuple[int, int], cols: int) -> int:
    return 1 << (int(cell[0]) * cols + int(cell[1]))


def spread(bits: int, rows: int, cols: int) -> int:
    """The cells of ``bits`` and their four neighbours inside the grid (Manhattan distance <= 1)."""
    every, not_first_column, not_last_column = _masks(rows, cols)
    east, west = (bits << 1) & not_first_column, (bits >> 1) & not_last_column
    return bits | east | west | ((bits << cols) & every) | (bits >> cols)


def reachable(free: int, start: int, rows: int, cols: int) -> int:
    """
    The free cells connected to the cells of ``start`` by moves between free cells (``start`` is taken as reached
    whether or not its cells are free).
    """
    reached = frontier = start
    while frontier:
        frontier = spread(frontier, rows, cols) & free & ~reached
        reached |= frontier
    return reached


def meeting_time(free: int, alpha: int, beta: int, rows: int, cols: int) -> float:
    """
    Fewest simultaneous steps (staying allowed) after which an agent starting on ``alpha`` and one starting on
    ``beta`` (single free cells) can stand at Manhattan distance <= 1 on free cells; ``inf`` if they never can.
    """
    within_alpha, within_beta, steps = alpha, beta, 0
    while not within_alpha & spread(within_beta, rows, cols):
        grown_alpha = spread(within_alpha, rows, cols) & free
        grown_beta = spread(within_beta, rows, cols) & free
        if grown_alpha == within_alpha and grown_beta == within_beta:
            return float("inf")
        within_alpha, within_beta, steps = grown_alpha, grown_beta, steps + 1
    return float(steps)
