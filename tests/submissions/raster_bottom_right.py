"""An honest mistake in the `raster` homework: a consistent bottom-right tie rule instead of top-left."""
import numpy as np


def edge_function(ax, ay, bx, by, px, py):
    return (bx - ax) * (py - ay) - (by - ay) * (px - ax)


def owns_edge(dx, dy):
    dx, dy = np.asarray(dx), np.asarray(dy)
    return (dy > 0) | ((dy == 0) & (dx > 0))


def perspective_barycentrics(lam, inv_w):
    q = lam * inv_w
    total = q.sum(axis=1, keepdims=True)
    safe = np.where(total > 0, total, 1.0)
    return np.where(total > 0, q / safe, 1.0 / 3.0)


def depth_test(z_new, z_old):
    return np.asarray(z_new) < np.asarray(z_old)
