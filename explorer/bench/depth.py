"""``explorer bench`` part ``depth``: depth precision as far/near grows — distinct depth levels
on a slanted plane and the z-fighting share of two nearly coincident planes, with the engine's
depth and with float32 and 24-bit depth buffers (the engine's depths rounded)."""
from __future__ import annotations

import numpy as np

from pipeline import Camera, Mesh, Scene, render

def _plane(z, half=3.0, tilt=0.0, yaw=0.0, name="plane"):
    """A square facing +z at depth z (world), optionally tilted about x by ``tilt`` degrees and
    then turned about y by ``yaw`` degrees (both: depth varies along rows and columns)."""
    from explorer.scenes import rotation, translation

    h = half
    m = Mesh([[-h, -h, 0], [h, -h, 0], [h, h, 0], [-h, h, 0]], [[0, 1, 2], [0, 2, 3]],
             normals=[[0, 0, 1]] * 4, name=name)
    m.transform = translation((0, 0, z)) @ rotation("y", yaw) @ rotation("x", tilt)
    return m


def depth_precision(cfg, log):
    dc = cfg["depth"]
    size = tuple(dc["size"])
    far = 20.0        # fixed; near = far / ratio (the surfaces stay between near and far)
    D = 10.0          # distance of the surfaces from the eye
    sep = 1e-4        # relative separation of the two planes of the z-fighting test
    rows = []
    for ratio in dc["ratios"]:
        near = far / ratio
        cam = Camera.look_at((0, 0, 0), (0, 0, -1), fov=20.0, near=near, far=far)
        # distinct depth levels on a plane slanted 60 deg and turned 35 deg (depth varies along
        # rows and columns, so every pixel has its own exact depth), spanning ~D +- 1
        slant = Scene(meshes=[_plane(-D, half=1.5, tilt=-60.0, yaw=35.0)], lights=[])
        f = render(slant, cam, "zbuffer", size)
        d = f.depth[f.depth < 1]
        q24 = np.round(d * (2**24 - 1))
        levels = {"float64": int(len(np.unique(d))),
                  "float32": int(len(np.unique(d.astype(np.float32)))),
                  "24-bit": int(len(np.unique(q24)))}
        # z-fighting: two copies of the slanted plane, the far one drawn FIRST and 1e-4 * D
        # behind the near one; ties go to the first drawn, so a pixel where the far plane shows
        # is a z-fighting pixel. float32 / 24-bit: the two planes' exact depths rounded, a pixel
        # fights when the rounded far depth is not larger than the near one.
        def pl(z, name="plane"):
            return _plane(z, half=1.5, tilt=-60.0, yaw=35.0, name=name)
        two = Scene(meshes=[pl(-D * (1 + sep), "far"), pl(-D, "near")], lights=[])
        f2 = render(two, cam, "zbuffer", size)
        covered = f2.depth < 1
        engine_share = float((f2.mesh[covered] == 0).mean())
        fa = render(Scene(meshes=[pl(-D * (1 + sep))], lights=[]), cam, "zbuffer", size)
        fb = render(Scene(meshes=[pl(-D)], lights=[]), cam, "zbuffer", size)
        both = (fa.depth < 1) & (fb.depth < 1)
        za, zb = fa.depth[both], fb.depth[both]
        f32 = float((za.astype(np.float32) <= zb.astype(np.float32)).mean())
        b24 = float((np.round(za * (2**24 - 1)) <= np.round(zb * (2**24 - 1))).mean())
        rows.append({"near_far_ratio": ratio, "near": near, "far": far,
                     "distinct_levels": levels, "slant_pixels": int(len(d)),
                     "zfight_share": {"engine": engine_share, "float32": f32, "24-bit": b24},
                     "separation": f"{sep:g} x distance ({D:g})"})
    return rows
