"""A slow, readable renderer: for each pixel, for each triangle, in plain Python.

Written from the lecture, independently of pipeline/'s vectorised code (it only reuses the
scene classes and camera matrices), so that tests can check the fast engine against it on small
images. No clipping: use scenes entirely in front of the near plane.
"""
from __future__ import annotations

import math

import numpy as np

from pipeline import DirectionalLight


def _norm(v):
    n = math.sqrt(sum(c * c for c in v))
    return [c / n for c in v] if n > 0 else [0.0, 0.0, 0.0]


def _dot(a, b):
    return sum(x * y for x, y in zip(a, b))


def slow_render(scene, camera, size, mode="phong", specular="blinn", tie_rule="top-left"):
    """Returns (face (H, W) int, color (H, W, 3) float, coverage (H, W) int) for modes
    zbuffer, minimal, phong (textbook conventions, one-sided)."""
    W, H = size
    view, proj = camera.view_matrix(), camera.projection_matrix(W / H)
    tris = []  # (face id, [(X, Y, z, w, world, normal) x 3], material)
    fid = 0
    for mesh in scene.meshes:
        M = mesh.transform
        Nm = np.linalg.inv(M[:3, :3]).T
        for f in mesh.faces:
            verts = []
            for vi in f:
                p = M @ np.append(mesh.vertices[vi], 1.0)
                c = proj @ view @ p
                w = c[3]
                xw = (c[0] / w + 1) * W / 2
                yw = (c[1] / w + 1) * H / 2
                zw = (c[2] / w + 1) / 2
                X = int(np.rint((xw - 0.5) * 256))
                Y = int(np.rint((yw - 0.5) * 256))
                fx, fy = (xw - 0.5) * 256, (yw - 0.5) * 256     # unsnapped, for interpolation
                verts.append((X, Y, zw, w, p[:3], Nm @ mesh.vertex_normals[vi], fx, fy))
            tris.append((fid, verts, mesh.material))
            fid += 1

    face = np.full((H, W), -1)
    color = np.zeros((H, W, 3))
    coverage = np.zeros((H, W), dtype=int)
    for row in range(H):
        for col in range(W):
            px, py = col * 256, (H - 1 - row) * 256     # pixel centre, GL rows from the bottom
            best = None                                  # (z, face, bary, material, verts)
            for fid, v, mat in tris:
                a2 = (v[1][0] - v[0][0]) * (v[2][1] - v[0][1]) - (v[2][0] - v[0][0]) * (v[1][1] - v[0][1])
                if a2 == 0:
                    continue
                order = [0, 1, 2] if a2 > 0 else [0, 2, 1]   # counter-clockwise
                inside = True
                for k in range(3):
                    ax, ay = v[order[k]][:2]
                    bx, by = v[order[(k + 1) % 3]][:2]
                    e = (bx - ax) * (py - ay) - (by - ay) * (px - ax)
                    dx, dy = bx - ax, by - ay
                    if tie_rule == "top-left":
                        owned = dy < 0 or (dy == 0 and dx < 0)
                    else:
                        owned = dy < 0 or (dy == 0 and dx > 0)
                    if not (e > 0 or (e == 0 and owned)):
                        inside = False
                        break
                if not inside:
                    continue
                coverage[row, col] += 1
                # Snapped positions decide coverage; attributes interpolate over the true ones.
                fa2 = (v[1][6] - v[0][6]) * (v[2][7] - v[0][7]) - (v[2][6] - v[0][6]) * (v[1][7] - v[0][7])
                lam = []
                for k in range(3):
                    a, b = v[(k + 1) % 3], v[(k + 2) % 3]
                    lam.append(((b[6] - a[6]) * (py - a[7]) - (b[7] - a[7]) * (px - a[6])) / fa2)
                z = sum(l * vk[2] for l, vk in zip(lam, v))
                q = [l / vk[3] for l, vk in zip(lam, v)]
                bary = [qk / sum(q) for qk in q]
                if mode == "minimal":
                    best = (z, fid, bary, mat, v)              # last drawn wins
                elif best is None or z < best[0]:
                    best = (z, fid, bary, mat, v)
            if best is None:
                color[row, col] = scene.background
                continue
            z, fid, bary, mat, v = best
            face[row, col] = fid
            if mode in ("minimal", "zbuffer"):
                color[row, col] = mat.color
                continue
            P = [sum(b * vk[4][i] for b, vk in zip(bary, v)) for i in range(3)]
            n = _norm([sum(b * vk[5][i] for b, vk in zip(bary, v)) for i in range(3)])
            vv = _norm([e - p for e, p in zip(camera.eye, P)])
            L = [mat.ka * ia * c for ia, c in zip(scene.ambient, mat.color)]
            for light in scene.lights:
                if isinstance(light, DirectionalLight):
                    l = [-d for d in light.direction]
                else:
                    l = _norm([lp - p for lp, p in zip(light.position, P)])
                I = [light.intensity * c for c in light.color]
                nl = _dot(n, l)
                if specular == "blinn":
                    s = _dot(n, _norm([a + b for a, b in zip(l, vv)]))
                else:
                    r = [2 * nl * nk - lk for nk, lk in zip(n, l)]
                    s = _dot(vv, r)
                spec = max(0.0, min(1.0, s)) ** mat.n if nl > 0 else 0.0
                for i in range(3):
                    L[i] += mat.kd * I[i] * mat.color[i] * max(0.0, nl)
                    L[i] += mat.ks * I[i] * mat.specular_color[i] * spec
            color[row, col] = [min(1.0, max(0.0, c)) for c in L]
    return face, color, coverage
