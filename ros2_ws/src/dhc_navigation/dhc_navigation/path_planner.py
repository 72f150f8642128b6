"""Shortest collision-free paths among disc obstacles (visibility graph), no ROS.

The navigator drives straight segments: between the bundle's waypoints, to a cluster's
entry point, to the depot. A ball on its post lies on such a segment more often than not
in a layout nobody tuned (a potential field alone then traps the robot in front of it).
:func:`plan_path` replaces the segment by the shortest polyline that keeps every disc
obstacle (a landmark, a standing robot) at least ``radius + clearance`` away: a visibility
graph over the vertices of regular polygons circumscribing the inflated discs, searched
with Dijkstra (scipy.sparse.csgraph). Obstacles that already contain the start or the goal are left out (the
robot is there already, or must go there), so a path always exists; if the goal is
unreachable (walled in) the straight segment is returned. Only obstacles within
``max(1 m, half the segment) + clearance`` of the straight segment enter the graph.
"""
import math

import numpy as np

__all__ = ["plan_path", "segment_clear"]


def _seg_dist(a, b, centers):
    """Distance of each centre ``(K, 2)`` from every segment ``a[i] -> b[i]``: ``(N, K)``."""
    ab = b - a                                           # (N, 2)
    ap = centers[None, :, :] - a[:, None, :]             # (N, K, 2)
    den = np.maximum((ab * ab).sum(-1), 1e-18)[:, None]
    t = np.clip((ap * ab[:, None, :]).sum(-1) / den, 0.0, 1.0)
    closest = a[:, None, :] + t[..., None] * ab[:, None, :]
    return np.linalg.norm(centers[None, :, :] - closest, axis=-1)


def segment_clear(a, b, obstacles, clearance):
    """Whether the segment ``a -> b`` keeps ``radius + clearance`` from every obstacle.

    Parameters
    ----------
    a, b : array_like, shape ``(2,)``
    obstacles : array_like, shape ``(K, 3)``
        ``[x, y, radius]`` per disc, m.
    clearance : float
        Extra distance, m (e.g. the robot radius plus a margin).
    """
    obs = np.asarray(obstacles, float).reshape(-1, 3)
    if not len(obs):
        return True
    d = _seg_dist(np.asarray(a, float)[None], np.asarray(b, float)[None], obs[:, :2])[0]
    return bool(np.all(d >= obs[:, 2] + clearance - 1e-9))


def plan_path(start, goal, obstacles, clearance, sides=12):
    """Shortest polyline from ``start`` to ``goal`` around disc obstacles.

    Parameters
    ----------
    start, goal : array_like, shape ``(2,)``
        m.
    obstacles : array_like, shape ``(K, 3)``
        ``[x, y, radius]`` per disc, m.
    clearance : float
        Every point of the path keeps ``radius + clearance`` from every obstacle's centre
        (obstacles containing the start or the goal excepted), m.
    sides : int
        Vertices of the polygon that replaces each inflated disc (>= 6).

    Returns
    -------
    ndarray, shape ``(P, 2)``
        Via points, then ``goal`` (the start is not included); ``[goal]`` if the straight
        segment is clear or no path exists.
    """
    s = np.asarray(start, float)[:2]
    g = np.asarray(goal, float)[:2]
    obs = np.asarray(obstacles, float).reshape(-1, 3)
    if len(obs):
        reach = obs[:, 2] + clearance
        keep = (np.linalg.norm(obs[:, :2] - s, axis=1) > reach) & (np.linalg.norm(obs[:, :2] - g, axis=1) > reach)
        obs = obs[keep]
    if not len(obs) or segment_clear(s, g, obs, clearance):
        return g[None].copy()
    # only obstacles near the segment can shape the shortest detour (keeps the graph small)
    band = max(1.0, 0.5 * float(np.linalg.norm(g - s))) + clearance
    obs = obs[_seg_dist(s[None], g[None], obs[:, :2])[0] <= band + obs[:, 2]]
    centers, radii = obs[:, :2], obs[:, 2] + clearance
    ang = 2 * math.pi * np.arange(sides) / sides
    ring = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    scale = 1.02 / math.cos(math.pi / sides)            # circumscribed, with 2 % to spare
    verts = (centers[:, None, :] + scale * radii[:, None, None] * ring[None]).reshape(-1, 2)
    inside = (np.linalg.norm(verts[:, None, :] - centers[None], axis=-1) < radii[None] - 1e-9).any(axis=1)
    verts = verts[~inside]
    nodes = np.vstack([s, g, verts])
    n = len(nodes)
    i, j = np.triu_indices(n, 1)
    d = _seg_dist(nodes[i], nodes[j], centers)
    ok = np.all(d >= radii[None] - 1e-9, axis=1)
    i, j = i[ok], j[ok]
    w = np.linalg.norm(nodes[i] - nodes[j], axis=1)
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra
    graph = coo_matrix((np.maximum(w, 1e-12), (i, j)), shape=(n, n)).tocsr()
    dist, prev = dijkstra(graph, directed=False, indices=0, return_predecessors=True)
    if not np.isfinite(dist[1]):
        return g[None].copy()
    path, u = [], 1
    while u != 0:
        path.append(nodes[u])
        u = int(prev[u])
    return np.array(path[::-1])
