"""A small, slow, independent NumPy model of what VTK draws: the judge between engine and reference.

It shares no code with ``pipeline`` (the engine) nor with ``explorer.reference``: visibility comes
from casting one ray per pixel centre (exact float64, not a rasteriser), and the colour from VTK's
OpenGL2 light loop as written in /work/shared/reference-facts.md (and read back from the shader VTK
compiles). All positions, normals and light directions are world space; the formula only needs
dot products, which are the same in view space.

Images are top-down (row 0 = top), shape (H, W, ...). Pixel (col, row) has its centre at GL window
coordinates (col + 0.5, H - row - 0.5).
"""
from __future__ import annotations

import numpy as np


def uv_sphere(n_theta: int = 8, n_phi: int = 6, radius: float = 1.0):
    """A coarse UV sphere around the origin, axis z: vertices (V, 3) float64 and faces (F, 3)
    int64, counter-clockwise seen from outside."""
    th = np.linspace(0, 2 * np.pi, n_theta, endpoint=False)
    ph = np.linspace(0, np.pi, n_phi + 1)[1:-1]
    verts = [[0.0, 0.0, radius]]
    for p in ph:
        verts += [[radius * np.sin(p) * np.cos(t), radius * np.sin(p) * np.sin(t),
                   radius * np.cos(p)] for t in th]
    verts.append([0.0, 0.0, -radius])
    south = len(verts) - 1
    faces = [[0, 1 + i, 1 + (i + 1) % n_theta] for i in range(n_theta)]
    for k in range(len(ph) - 1):
        a, b = 1 + k * n_theta, 1 + (k + 1) * n_theta
        for i in range(n_theta):
            j = (i + 1) % n_theta
            faces += [[a + i, b + i, b + j], [a + i, b + j, a + j]]
    a = 1 + (len(ph) - 1) * n_theta
    faces += [[a + i, south, a + (i + 1) % n_theta] for i in range(n_theta)]
    return np.array(verts), np.array(faces, dtype=np.int64)


def pixel_rays(camera, size):
    """Rays through every pixel centre: origins and directions, (H, W, 3) float64 world space."""
    w, h = size
    col, row = np.meshgrid(np.arange(w), np.arange(h))
    xn = 2 * (col + 0.5) / w - 1
    yn = 2 * (h - row - 0.5) / h - 1
    inv = np.linalg.inv(camera.view_matrix())
    if camera.projection == "perspective":
        t = np.tan(np.radians(camera.fov) / 2)
        d_view = np.stack([xn * t * w / h, yn * t, -np.ones_like(xn)], -1)
        o = np.broadcast_to(np.asarray(camera.eye, dtype=np.float64), d_view.shape)
    else:
        half = camera.height / 2
        o_view = np.stack([xn * half * w / h, yn * half, np.zeros_like(xn)], -1)
        o = o_view @ inv[:3, :3].T + inv[:3, 3]
        d_view = np.broadcast_to(np.array([0.0, 0.0, -1.0]), o.shape)
    return np.ascontiguousarray(o), d_view @ inv[:3, :3].T


def raycast(origins, dirs, tris, chunk=1 << 21):
    """Nearest hit of each ray, in chunks of about ``chunk`` ray-triangle pairs (bounded memory).
    See ``_raycast``."""
    shape = origins.shape[:-1]
    o, d = origins.reshape(-1, 3), dirs.reshape(-1, 3)
    step = max(1, chunk // max(1, len(tris)))
    parts = [_raycast(o[i:i + step], d[i:i + step], tris) for i in range(0, len(o), step)]
    t, face, bary = (np.concatenate(p) for p in zip(*parts))
    return t.reshape(shape), face.reshape(shape), bary.reshape(shape + (3,))


def _raycast(origins, dirs, tris):
    """Nearest hit of each ray with triangles ``tris`` (F, 3, 3) (Moller-Trumbore, both sides).

    Returns ``t`` (H, W) float64 (inf: miss), ``face`` (H, W) int64 (-1: miss) and ``bary``
    (H, W, 3) float64 barycentrics of the hit point on the 3D triangle. Barycentrics of the
    surface point ARE the perspective-correct interpolation weights."""
    v0, e1, e2 = tris[:, 0], tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]
    d = dirs[..., None, :]
    s = origins[..., None, :] - v0
    p = np.cross(d, e2)
    q = np.cross(s, e1)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / np.einsum("fk,...fk->...f", e1, p)
        u = np.einsum("...fk,...fk->...f", s, p) * inv
        v = np.einsum("...fk,...fk->...f", d, q) * inv
        t = np.einsum("fk,...fk->...f", e2, q) * inv
    ok = (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0) & np.isfinite(t)
    t = np.where(ok, t, np.inf)
    face = np.argmin(t, -1)
    pick = lambda a: np.take_along_axis(a, face[..., None], -1)[..., 0]  # noqa: E731
    tt, uu, vv = pick(t), pick(u), pick(v)
    hit = np.isfinite(tt)
    bary = np.where(hit[..., None], np.stack([1 - uu - vv, uu, vv], -1), 0.0)
    return tt, np.where(hit, face, -1), bary


def vtk_shade(P, n, eye, lights, material, ambient, parallel_dir=None):
    """VTK's per-fragment colour (OpenGL2, non-PBR), unclamped: (..., 3) float64.

    ``P`` (..., 3) surface points, ``n`` (..., 3) unit normals already flipped toward the viewer
    side chosen by screen winding, ``eye`` (3,), all world space. V = normalize(eye - P) (VTK uses
    a local viewer even for a parallel camera). Ambient: ka * (I_a * C_d), which is what
    ``explorer.reference`` feeds VTK as its ambient colour."""
    P = np.asarray(P, dtype=np.float64)
    V = np.asarray(eye, dtype=np.float64) - P
    with np.errstate(invalid="ignore", divide="ignore"):
        V = V / np.linalg.norm(V, axis=-1, keepdims=True)
    cd, cs = np.asarray(material.color), np.asarray(material.specular_color)
    diffuse = np.zeros(P.shape)
    specular = np.zeros(P.shape)
    for light in lights:
        if hasattr(light, "direction"):  # directional: Ld = direction of travel
            ld = np.broadcast_to(np.asarray(light.direction), P.shape)
            att = np.ones(P.shape[:-1])
        else:
            ld = P - np.asarray(light.position)
            dist = np.linalg.norm(ld, axis=-1)
            with np.errstate(invalid="ignore", divide="ignore"):
                ld = ld / dist[..., None]
            a0, a1, a2 = light.attenuation
            att = 1.0 / (a0 + a1 * dist + a2 * dist ** 2)
        df = np.maximum(0.0, att * np.einsum("...k,...k", n, -ld))
        r = ld - 2 * np.einsum("...k,...k", n, ld)[..., None] * n  # GLSL reflect(Ld, n)
        sf = np.sign(df) * att * np.maximum(1e-5, np.einsum("...k,...k", r, V)) ** material.n
        rgb = light.intensity * np.asarray(light.color)
        diffuse += df[..., None] * rgb
        specular += sf[..., None] * rgb
    return (material.ka * np.asarray(ambient) * cd + diffuse * (material.kd * cd)
            + specular * (material.ks * cs))


def quantize(c):
    """float colour -> int levels: clamp to [0, 1], round half up (NaN -> 0)."""
    c = np.nan_to_num(np.asarray(c, dtype=np.float64), nan=0.0)
    return np.floor(np.clip(c, 0, 1) * 255 + 0.5).astype(np.int64)


class Model:
    """Ray-cast a scene and shade it per mode the way VTK (and the engine's ``conventions="vtk"``)
    should. Meshes are concatenated in scene order (faces numbered like ``Frame.face``).
    Attributes, (H, W, ...) top-down, world space: ``hit`` bool, ``face`` (-1 miss), ``bary``,
    ``P`` points, ``front`` bool (counter-clockwise on screen), ``depth`` float64 window depth
    (1.0 on a miss), ``inner`` bool: hit and every barycentric > ``margin`` (away from edges,
    where a rasteriser and a ray caster may pick different faces)."""

    def __init__(self, scene, camera, size, margin=0.02):
        self.scene, self.camera, self.size = scene, camera, size
        w, h = size
        pts, nrm, faces, owner = [], [], [], []
        offset = 0
        for k, mesh in enumerate(scene.meshes):
            T = mesh.transform
            pts.append(mesh.vertices @ T[:3, :3].T + T[:3, 3])
            n = mesh.vertex_normals @ np.linalg.inv(T[:3, :3])   # inverse-transpose
            nrm.append(n / np.linalg.norm(n, axis=1, keepdims=True))
            faces.append(mesh.faces + offset)
            owner.append(np.full(len(mesh.faces), k))
            offset += len(mesh.vertices)
        self.pts, self.nrm = np.concatenate(pts), np.concatenate(nrm)
        self.faces, self.owner = np.concatenate(faces), np.concatenate(owner)
        tris = self.pts[self.faces]
        fn = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
        self.fn = fn / np.linalg.norm(fn, axis=1, keepdims=True)
        o, d = pixel_rays(camera, size)
        t, self.face, self.bary = raycast(o, d, tris)
        self.hit = self.face >= 0
        self.P = np.where(self.hit[..., None], o + np.where(np.isfinite(t), t, 0)[..., None] * d,
                          0.0)
        self.fi = fi = np.where(self.hit, self.face, 0)
        to_eye = np.asarray(camera.eye) - self.P if camera.projection == "perspective" else -d
        self.front = np.einsum("...k,...k", self.fn[fi], to_eye) > 0
        self.inner = self.hit & (self.bary.min(-1) > margin)
        view = camera.view_matrix()
        pv = self.P @ view[:3, :3].T + view[:3, 3]
        clip = np.concatenate([pv, np.ones(pv.shape[:-1] + (1,))], -1) @ \
            camera.projection_matrix(w / h).T
        with np.errstate(invalid="ignore", divide="ignore"):
            z = (clip[..., 2] / clip[..., 3] + 1) / 2
        self.depth = np.where(self.hit, z, 1.0)

    def _flip(self, n):
        return np.where(self.front[..., None], n, -n)

    def colour(self, mode):
        """(H, W, 3) int levels of ``mode`` (background colour where nothing is hit)."""
        sc = self.scene
        eye = np.asarray(self.camera.eye)
        out = np.broadcast_to(np.asarray(sc.background, dtype=np.float64), self.P.shape).copy()
        vf = self.faces[self.fi]                                   # (H, W, 3) vertex ids
        for k, mesh in enumerate(sc.meshes):
            sel = self.hit & (self.owner[self.fi] == k)
            mat = mesh.material
            if mode == "phong":
                n = np.einsum("...i,...ik->...k", self.bary, self.nrm[vf])
                with np.errstate(invalid="ignore", divide="ignore"):
                    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
                c = vtk_shade(self.P, self._flip(n), eye, sc.lights, mat, sc.ambient)
            elif mode == "flat":
                c = vtk_shade(self.P, self._flip(self.fn[self.fi]), eye, sc.lights, mat,
                              sc.ambient)
            elif mode == "gouraud":
                cf = vtk_shade(self.pts, self.nrm, eye, sc.lights, mat, sc.ambient)
                cb = vtk_shade(self.pts, -self.nrm, eye, sc.lights, mat, sc.ambient)
                per_vertex = np.where(self.front[..., None, None], cf[vf], cb[vf])  # (H,W,3,3)
                c = np.einsum("...i,...ik->...k", self.bary, per_vertex)  # perspective-correct
            elif mode in ("zbuffer", "minimal"):
                c = np.broadcast_to(np.asarray(mat.color), self.P.shape)
            else:
                raise ValueError(mode)
            out[sel] = c[sel]
        return quantize(out)


def clip_to_viewport(xy_window, size):
    """Sutherland-Hodgman clip of a polygon (N, 2) in window coordinates against the viewport
    rectangle 0 <= x <= W, 0 <= y <= H. Returns (M, 2) float64 (M = 0 when nothing is left).

    llvmpipe does this: a triangle that leaves the viewport is clipped to it, and the NEW vertices
    are snapped to 1/256 pixel like the others, which moves its edges slightly (measured)."""
    w, h = size
    poly = [np.asarray(p, dtype=np.float64) for p in xy_window]
    for axis, bound, keep_below in ((0, 0.0, False), (0, w, True), (1, 0.0, False), (1, h, True)):
        out = []
        for i, a in enumerate(poly):
            b = poly[(i + 1) % len(poly)]
            a_in = a[axis] <= bound if keep_below else a[axis] >= bound
            b_in = b[axis] <= bound if keep_below else b[axis] >= bound
            if a_in:
                out.append(a)
            if a_in != b_in:
                out.append(a + (bound - a[axis]) / (b[axis] - a[axis]) * (b - a))
        poly = out
        if not poly:
            break
    return np.array(poly, dtype=np.float64).reshape(-1, 2)


def snapped_coverage(xy_window, size, rule="bottom-left", clip=True):
    """Coverage of ONE triangle (or convex polygon) by the rule llvmpipe uses: clipped to the
    viewport (``clip``), vertices snapped to 1/256 pixel, integer edge functions at pixel centres,
    ties decided by ``rule`` ("bottom-left" or "top-left", in GL window coordinates with y up).
    ``xy_window`` (N, 2) window coordinates. Returns (H, W) bool, top-down."""
    w, h = size
    poly = clip_to_viewport(xy_window, size) if clip else np.asarray(xy_window, dtype=np.float64)
    if len(poly) < 3:
        return np.zeros((h, w), dtype=bool)
    v = np.round((poly - 0.5) * 256).astype(np.int64)
    nxt = np.roll(v, -1, axis=0)
    area2 = int(np.sum(v[:, 0] * nxt[:, 1] - nxt[:, 0] * v[:, 1]))
    if area2 == 0:
        return np.zeros((h, w), dtype=bool)
    if area2 < 0:
        v = v[::-1]  # make it counter-clockwise (y up)
    gx, gy = np.meshgrid(np.arange(w, dtype=np.int64) * 256, np.arange(h, dtype=np.int64) * 256)
    inside = np.ones((h, w), dtype=bool)
    for i in range(len(v)):
        a, b = v[i], v[(i + 1) % len(v)]
        dx, dy = int(b[0] - a[0]), int(b[1] - a[1])
        if dx == 0 and dy == 0:
            continue  # two clipped vertices snapped together
        e = dx * (gy - a[1]) - dy * (gx - a[0])  # > 0 strictly inside (CCW)
        if rule == "bottom-left":  # CCW, y up: left edges run down, bottom edges run right
            owns = dy < 0 or (dy == 0 and dx > 0)
        elif rule == "top-left":   # CCW, y up: left edges run down, top edges run left
            owns = dy < 0 or (dy == 0 and dx < 0)
        else:
            raise ValueError(rule)
        inside &= (e > 0) | ((e == 0) & owns)
    return inside[::-1]  # GL rows are bottom-up
