"""Short-horizon search on the local costmap: the APF's escape from local minima.

A shortest path over the 8-connected grid of cells whose centre keeps the robot clear (cost
below Nav2's inscribed value), with the inflation cost as a soft penalty so the path keeps its
distance from obstacles. scipy's Dijkstra runs on a sparse graph built without Python loops.

Example:
    >>> cost = np.zeros((20, 20), np.uint8); cost[5:15, 10] = 254   # a wall
    >>> path = shortest_path(cost, (10, 5), (10, 15))
    >>> path[0], path[-1], all(cost[i, j] < 253 for i, j in path)
    ((10, 5), (10, 15), True)
"""

from __future__ import annotations

import math

import numpy as np

from coego_nav.costmap import INSCRIBED, LETHAL

UNKNOWN_WEIGHT = 2.0
_STEPS = ((0, 1, 1.0), (1, 0, 1.0), (1, 1, math.sqrt(2)), (1, -1, math.sqrt(2)))


def _graph(cost: np.ndarray, passable: np.ndarray, penalty: float, extra):
    from scipy.sparse import coo_matrix

    nx, ny = cost.shape
    idx = np.arange(nx * ny).reshape(nx, ny)
    weight_cell = 1.0 + penalty * cost.astype(np.float64) / 252.0
    if extra is not None:
        weight_cell = weight_cell + extra
    rows, cols, weights = [], [], []
    for di, dj, length in _STEPS:  # four edge directions, each a vectorized slice
        a = (slice(0, nx - di), slice(max(0, -dj), ny - max(0, dj)))
        b = (slice(di, nx), slice(max(0, dj), ny - max(0, -dj)))
        ok = passable[a] & passable[b]
        rows.append(idx[a][ok])
        cols.append(idx[b][ok])
        weights.append(length * 0.5 * (weight_cell[a][ok] + weight_cell[b][ok]))
    r, c, w = np.concatenate(rows), np.concatenate(cols), np.concatenate(weights)
    return coo_matrix((w, (r, c)), shape=(nx * ny, nx * ny)).tocsr()


def path_toward(cost: np.ndarray, start: tuple[int, int], goal_ij: tuple[float, float],
                penalty: float = 4.0, extra: np.ndarray | None = None,
                end_max_cost: int = 128) -> list[tuple[int, int]]:
    """Cells from `start` toward `goal_ij` (a fractional cell position): to the goal itself
    when it is on the map, else to the edge cell (cost below `end_max_cost`) with the least
    estimated total, path so far plus the straight rest. One Dijkstra from the start;
    `[start]` alone when the goal cannot be reached.

    `extra` adds a per-cell weight (e.g. to keep a search on one side).
    """
    from scipy.sparse.csgraph import dijkstra

    nx, ny = cost.shape
    passable = cost < INSCRIBED
    si, sj = start
    # The robot may already be inside the inflation: its own cell, and neighbours no deeper
    # in it, stay passable, so it can climb out but never ratchet further in.
    near = (slice(max(0, si - 1), si + 2), slice(max(0, sj - 1), sj + 2))
    passable[near] |= (cost[near] < LETHAL) & (cost[near] <= cost[si, sj])
    passable[si, sj] = True
    graph = _graph(cost, passable, penalty, extra)
    start_idx = si * ny + sj
    dist, pred = dijkstra(graph, directed=False, indices=start_idx, return_predecessors=True)
    gi, gj = int(math.floor(goal_ij[0] + 0.5)), int(math.floor(goal_ij[1] + 0.5))
    if 0 <= gi < nx and 0 <= gj < ny:  # the goal is on the map: reach it, or say we cannot
        if not np.isfinite(dist[gi * ny + gj]):
            return [start]
        node = gi * ny + gj
    else:
        # Off the map: leave it through the edge cell with the least A* estimate, the path
        # so far plus the straight rest (what lies beyond the edge is not known yet).
        edge = np.zeros((nx, ny), bool)
        edge[[0, -1], :] = edge[:, [0, -1]] = True
        edge &= cost < end_max_cost
        cells = np.flatnonzero(edge.reshape(-1) & np.isfinite(dist))
        if len(cells) == 0:
            return [start]
        ii, jj = np.divmod(cells, ny)
        rest = np.hypot(ii - goal_ij[0], jj - goal_ij[1])
        # unknown ground beyond the edge counts double, so the exit nearest the goal wins
        # over one that is cheap to reach but leaves the goal as far as before
        node = int(cells[np.argmin(dist[cells] + UNKNOWN_WEIGHT * rest)])
    path = [divmod(node, ny)]
    while node != start_idx:  # back along the predecessor tree: path length, not grid size
        node = int(pred[node])
        path.append(divmod(node, ny))
    return path[::-1]


def shortest_path(cost: np.ndarray, start: tuple[int, int], goal: tuple[int, int],
                  penalty: float = 4.0) -> list[tuple[int, int]] | None:
    """Cells from `start` to exactly `goal`, or None when `goal` cannot be reached."""
    path = path_toward(cost, start, goal, penalty)
    return path if tuple(path[-1]) == tuple(goal) else None


def segment_clear(cost: np.ndarray, a_ij, b_ij, below: int = INSCRIBED) -> bool:
    """True when every cell on the straight segment a -> b costs less than `below`."""
    a, b = np.asarray(a_ij, float), np.asarray(b_ij, float)
    n = int(np.ceil(np.abs(b - a).max() * 2)) + 1
    t = np.linspace(0.0, 1.0, n)[:, None]
    cells = np.floor(a + (b - a) * t + 0.5).astype(int)
    nx, ny = cost.shape
    inside = (cells[:, 0] >= 0) & (cells[:, 0] < nx) & (cells[:, 1] >= 0) & (cells[:, 1] < ny)
    cells = cells[inside]
    return bool((cost[cells[:, 0], cells[:, 1]] < below).all())
