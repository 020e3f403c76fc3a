"""The analytic ground truth: a TRUE sphere, ray-cast and shaded exactly at every pixel.

``true_sphere(centre, radius, scene, camera, size, samples=1, specular="blinn")`` renders the
sphere ``|P - centre| = radius`` (not a tessellation of it) through ``camera`` with the scene's
lights, ambient light and one ``Material``, using the lecture's model term by term, the same model
the engine evaluates (pipeline/shade.py):

    L = k_a I_a C + sum_i [ k_d I_i C max(0, n·l_i) + k_s I_i C_s spec_i ]
    blinn:  spec_i = max(0, n·h_i)^n,  h = normalize(l + v)
    phong:  spec_i = max(0, v·r_i)^n,  r = 2 (n·l) n - l
    spec_i = 0 where n·l_i <= 0 (a light behind the surface gives no highlight)

with the exact sphere normal n = (P - centre) / radius, the exact hit point P, a local viewer
v = normalize(eye - P) (orthographic camera: v = -view direction), l and I_i as in the engine
(directional: l = -direction; point: l = normalize(position - P), I_i divided by
a0 + a1 d + a2 d^2). The sphere is seen from outside, so only front faces are visible and two-sided
lighting makes no difference. Nothing here is shared with the engine's code: it is written again
from the formula, so that an engine bug cannot cancel out of the comparison.

What the comparison against it shows: a tessellated mesh differs from this image by its
TESSELLATION error (the silhouette is a polygon, interpolated normals are not the exact ones) and by
its INTERPOLATION error (flat: one colour per face; Gouraud: colours interpolated from the vertices,
so a highlight between vertices is lost; Phong: normals interpolated, close to exact).

Pixel sampling follows the engine's conventions: the image is top-down, pixel (x, y) has its
sample at the centre (x + 0.5, y + 0.5) (y measured from the top). With ``samples = k > 1`` each
pixel is sampled on a regular k x k grid at ((x + (i + 0.5) / k), ...) and the k^2 samples are
averaged (a box filter; background samples count with the background colour) — the same
supersampling the benchmark applies to the engine (render at k x the size, box-filter down).

Pure NumPy; works in row blocks, so memory stays bounded at any size.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline import Camera, DirectionalLight, Material, PointLight, Scene


@dataclass
class TrueSphere:
    """The analytic image. All arrays top-down (H, W, ...), float64.

    - ``color``     (H, W, 3) linear RGB in [0, 1] (clamped per sample, then box-filtered);
      background = ``scene.background``.
    - ``coverage``  (H, W) share of the pixel's samples that hit the sphere (0..1; 0 or 1 when
      ``samples == 1``).
    - ``depth``     (H, W) window depth in [0, 1] of the centre-most sample (OpenGL: 0 = near),
      1.0 where it missed (only meaningful for ``samples == 1``).
    - ``terms``     dict "ambient", "diffuse", "specular" (H, W, 3), unclamped, box-filtered,
      0 on the background.
    - ``samples``   k; ``ms`` wall time of the call.
    """

    color: np.ndarray
    coverage: np.ndarray
    depth: np.ndarray
    terms: dict
    samples: int
    ms: float

    @property
    def mask(self) -> np.ndarray:
        """(H, W) bool: pixels fully covered (every sample hit the sphere)."""
        return self.coverage >= 1.0


def _unit(v):
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, n, out=np.zeros_like(v), where=n > 0)


def _rays(camera: Camera, size, xs, ys):
    """World-space ray origins and unit directions through window points (xs, ys) given in
    pixels from the top-left corner. Inverts the engine's own view and projection matrices:
    a window point maps to NDC (x_w / W * 2 - 1, 1 - y_top / H * 2) and is unprojected at the
    near (z_ndc = -1) and far (z_ndc = +1) planes."""
    width, height = size
    m = camera.projection_matrix(width / height) @ camera.view_matrix()
    inv = np.linalg.inv(m)
    xn = xs / width * 2.0 - 1.0
    yn = 1.0 - ys / height * 2.0
    pts = []
    for zn in (-1.0, 1.0):
        h = np.stack([xn, yn, np.full_like(xn, zn), np.ones_like(xn)], axis=-1) @ inv.T
        pts.append(h[..., :3] / h[..., 3:4])
    near, far = pts
    return near, _unit(far - near), m


def _shade(P, n, v, lights, material: Material, Ia, specular):
    """The lecture's model at points P (N, 3) with unit normals n and view vectors v."""
    C = np.asarray(material.color)
    Cs = np.asarray(material.specular_color)
    amb = np.broadcast_to(material.ka * np.asarray(Ia) * C, P.shape).copy()
    dif = np.zeros_like(P)
    spe = np.zeros_like(P)
    for light in lights:
        if isinstance(light, DirectionalLight):
            l = np.broadcast_to(-np.asarray(light.direction), P.shape)
            I = np.broadcast_to(light.intensity * np.asarray(light.color), P.shape)
        elif isinstance(light, PointLight):
            to_light = np.asarray(light.position) - P
            d = np.linalg.norm(to_light, axis=1)
            l = _unit(to_light)
            a0, a1, a2 = light.attenuation
            I = (light.intensity * np.asarray(light.color))[None, :] / (a0 + a1 * d + a2 * d * d)[:, None]
        else:
            raise ValueError(f"unsupported light {type(light).__name__}")
        nl = np.sum(n * l, axis=1)
        lit = nl > 0
        dif += (material.kd * np.maximum(nl, 0.0))[:, None] * C * I
        if specular == "blinn":
            base = np.sum(n * _unit(l + v), axis=1)
        elif specular == "phong":
            r = 2.0 * nl[:, None] * n - l
            base = np.sum(v * r, axis=1)
        else:
            raise ValueError(f"specular must be 'blinn' or 'phong', got {specular!r}")
        base = np.clip(base, 0.0, 1.0)
        if material.n == 0:
            s = np.ones_like(base)
        else:
            with np.errstate(divide="ignore", under="ignore"):
                s = np.where(base > 0, np.exp(material.n * np.log(np.maximum(base, 1e-300))), 0.0)
        s = np.where(lit, s, 0.0)
        spe += (material.ks * s)[:, None] * Cs * I
    return amb, dif, spe


def true_sphere(centre, radius: float, scene: Scene, camera: Camera, size, *, samples: int = 1,
                specular: str = "blinn", material: Material | None = None,
                block_rows: int = 64) -> TrueSphere:
    """Ray-cast the exact sphere (``centre``, ``radius``, world space) and shade it with
    ``scene.lights``, ``scene.ambient`` and ``material`` (default: the first mesh's material).

    ``size`` = (W, H); ``samples`` = k: k x k box-filtered samples per pixel; ``specular``:
    "blinn" | "phong". Hits are kept between the camera's near and far planes (the engine clips
    there too). Returns a ``TrueSphere``.
    """
    import time

    t0 = time.perf_counter()
    width, height = (int(s) for s in size)
    k = int(samples)
    if k < 1:
        raise ValueError(f"samples must be >= 1, got {samples!r}")
    if material is None:
        material = scene.meshes[0].material
    c = np.asarray(centre, dtype=np.float64)
    r = float(radius)
    bg = np.asarray(scene.background, dtype=np.float64)
    lights = list(scene.lights)
    forward = np.subtract(camera.target, camera.eye)
    forward = forward / np.linalg.norm(forward)

    color = np.zeros((height, width, 3))
    cover = np.zeros((height, width))
    depth = np.ones((height, width))
    terms = {t: np.zeros((height, width, 3)) for t in ("ambient", "diffuse", "specular")}
    offs = (np.arange(k) + 0.5) / k
    centre_sample = (k - 1) // 2  # the sample nearest the pixel centre (the centre when k is odd)
    for y0 in range(0, height, block_rows):
        y1 = min(height, y0 + block_rows)
        # sample grid of this block: (rows, k, W, k)
        ys = (np.arange(y0, y1)[:, None] + offs[None, :])[:, :, None, None]
        xs = (np.arange(width)[:, None] + offs[None, :])[None, None, :, :]
        ys, xs = np.broadcast_arrays(ys, xs)
        shape = ys.shape
        o, d, m = _rays(camera, (width, height), xs.reshape(-1), ys.reshape(-1))
        # |o + t d - c|^2 = r^2, |d| = 1:  t^2 + 2 b t + q = 0
        oc = o - c
        b = np.sum(oc * d, axis=1)
        q = np.sum(oc * oc, axis=1) - r * r
        disc = b * b - q
        hit = disc >= 0
        sq = np.sqrt(np.maximum(disc, 0.0))
        t = -b - sq                        # nearer root (outside the sphere: the front surface)
        t_far = -b + sq
        t = np.where(t >= 0, t, t_far)     # origin inside the sphere: the far root
        P = o + t[:, None] * d
        clip = np.concatenate([P, np.ones((len(P), 1))], axis=1) @ m.T
        with np.errstate(divide="ignore", invalid="ignore"):
            zw = (clip[:, 2] / clip[:, 3] + 1.0) / 2.0
        hit &= (t >= 0) & (clip[:, 3] > 0) & (zw >= 0) & (zw <= 1)
        idx = np.flatnonzero(hit)
        Ph = P[idx]
        n = (Ph - c) / r
        if camera.projection == "orthographic":
            v = np.broadcast_to(-forward, Ph.shape)
        else:
            v = _unit(np.asarray(camera.eye) - Ph)
        amb, dif, spe = _shade(Ph, n, v, lights, material, scene.ambient, specular)
        samp = np.broadcast_to(bg, (len(P), 3)).copy()
        samp[idx] = np.clip(amb + dif + spe, 0.0, 1.0)
        rows = y1 - y0

        def box(a):
            a = a.reshape(shape + a.shape[1:])
            return a.mean(axis=(1, 3))

        color[y0:y1] = box(samp)
        cover[y0:y1] = box(hit.astype(np.float64))
        for name, val in (("ambient", amb), ("diffuse", dif), ("specular", spe)):
            full = np.zeros((len(P), 3))
            full[idx] = val
            terms[name][y0:y1] = box(full)
        zc = np.where(hit, zw, 1.0).reshape(shape)[:, centre_sample, :, centre_sample]
        depth[y0:y1] = zc.reshape(rows, width)
    return TrueSphere(color, cover, depth, terms, k, (time.perf_counter() - t0) * 1e3)


def box_filter(img: np.ndarray, k: int) -> np.ndarray:
    """(k H, k W, ...) -> (H, W, ...): mean over k x k blocks (the supersampling resolve)."""
    if k == 1:
        return img
    h, w = img.shape[0] // k, img.shape[1] // k
    return img.reshape((h, k, w, k) + img.shape[2:]).mean(axis=(1, 3))
