"""Stress suite: random meshes, cameras and lights (hypothesis) and hand-made worst cases.

Every render must hold these invariants (``check_frame``): no NaN or Inf in any buffer, colours
and depth in [0, 1], background exactly where nothing was drawn, face ids in range. On top:
watertight coverage of screen-filling surfaces, scale invariance, far-from-origin translation,
depth precision at huge far/near ratios, 0 .. 1e6 triangles, zero-length normals, a light at the
surface point, degenerate and sliver triangles, triangles crossing the near plane or behind the eye.

Kept small (images of a few hundred to a few thousand pixels, tens of examples) so the whole file
runs in well under a minute on 2 cores. Failures found here are engine bugs: each case stays as a
regression test.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from pipeline import (Camera, DirectionalLight, Material, Mesh, PointLight, Scene, render)

MODES = ("minimal", "zbuffer", "flat", "gouraud", "phong")
SETTINGS = settings(max_examples=100, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


# ---------------------------------------------------------------------------------------------
def check_frame(frame, n_faces=None):
    """The invariants every Frame must satisfy; returns the frame."""
    h, w = frame.height, frame.width
    bufs = {"color": frame.color, "depth": frame.depth, "bary": frame.bary,
            "normal": frame.normal, "position": frame.position}
    for name in frame.terms:
        bufs[f"terms[{name}]"] = frame.terms[name]
    for name, b in bufs.items():
        b = np.asarray(b)
        assert b.shape[:2] == (h, w), name
        assert np.isfinite(b).all(), f"{name} holds NaN or Inf at {np.argwhere(~np.isfinite(b))[:3]}"
    assert frame.color.min() >= 0.0 and frame.color.max() <= 1.0
    assert frame.depth.min() >= 0.0 and frame.depth.max() <= 1.0
    drawn = frame.face >= 0
    assert (frame.depth[~drawn] == 1.0).all(), "background depth must be 1.0"
    assert np.allclose(frame.color[~drawn], frame.background), "background colour"
    assert (frame.coverage[drawn] >= 1).all(), "a visible pixel with no fragment"
    assert (frame.coverage >= 0).all()
    if n_faces is not None:
        assert frame.face.max() < n_faces
    assert frame.face.min() >= -1
    rgb = frame.rgb8()
    assert rgb.dtype == np.uint8 and rgb.shape == (h, w, 3)
    return frame


# ---------------------------------------------------------------------------------------------
# Strategies
finite = dict(allow_nan=False, allow_infinity=False)
coord = st.floats(-2.0, 2.0, **finite)


@st.composite
def meshes(draw, max_vertices=24, max_faces=40):
    nv = draw(st.integers(3, max_vertices))
    v = np.array(draw(st.lists(st.tuples(coord, coord, coord), min_size=nv, max_size=nv)))
    nf = draw(st.integers(1, max_faces))
    f = np.array(draw(st.lists(st.tuples(*(st.integers(0, nv - 1),) * 3),
                               min_size=nf, max_size=nf)))
    normals = None
    if draw(st.booleans()):
        normals = np.array(draw(st.lists(st.tuples(coord, coord, coord), min_size=nv,
                                         max_size=nv)))
        if draw(st.booleans()):
            normals[: nv // 3] = 0.0  # zero-length normals
    mat = Material(color=draw(st.tuples(*(st.floats(0, 1),) * 3)), ka=draw(st.floats(0, 1)),
                   kd=draw(st.floats(0, 1)), ks=draw(st.floats(0, 1)),
                   n=draw(st.sampled_from([0.0, 0.5, 1.0, 8.0, 32.0, 200.0])))
    return Mesh(v, f, normals=normals, material=mat)


@st.composite
def directions(draw):
    d = np.array(draw(st.tuples(coord, coord, coord)))
    assume(np.linalg.norm(d) > 1e-3)
    return d / np.linalg.norm(d)


@st.composite
def cameras(draw):
    d = draw(directions())
    dist = draw(st.floats(2.5, 10.0))
    target = np.array(draw(st.tuples(*(st.floats(-0.5, 0.5),) * 3)))
    eye = target + dist * d
    up = (0, 1, 0) if abs(d[1]) < 0.99 else (1, 0, 0)
    near = draw(st.sampled_from([1e-3, 0.1, 1.0, 3.0]))
    far = near * draw(st.sampled_from([10.0, 1e3, 1e7]))
    if draw(st.booleans()):
        return Camera.look_at(eye, target, up, fov=draw(st.floats(5.0, 150.0)), near=near,
                              far=far)
    return Camera.orthographic(eye, target, up, height=draw(st.floats(0.5, 6.0)), near=near,
                               far=far)


@st.composite
def lights(draw, mesh=None):
    out = []
    for _ in range(draw(st.integers(0, 3))):
        color = draw(st.tuples(*(st.floats(0, 1),) * 3))
        intensity = draw(st.sampled_from([0.0, 0.5, 1.0, 3.0]))
        if draw(st.booleans()):
            out.append(DirectionalLight(direction=draw(directions()), color=color,
                                        intensity=intensity))
        else:
            at_vertex = mesh is not None and draw(st.booleans())
            if at_vertex:
                pos = mesh.vertices[draw(st.integers(0, len(mesh.vertices) - 1))]  # at a vertex
            else:
                pos = draw(st.tuples(*(st.floats(-4, 4),) * 3))
            att = draw(st.sampled_from([(1.0, 0.0, 0.0), (0.5, 0.2, 0.1), (0.0, 0.0, 1.0)]))
            out.append(PointLight(position=pos, color=color, intensity=intensity,
                                  attenuation=att))
    return out


@st.composite
def scenes(draw):
    mlist = draw(st.lists(meshes(), min_size=1, max_size=2))
    ls = draw(lights(mlist[0]))
    return Scene(meshes=mlist, lights=ls, ambient=draw(st.tuples(*(st.floats(0, 1),) * 3)),
                 background=draw(st.tuples(*(st.floats(0, 1),) * 3)))


# ---------------------------------------------------------------------------------------------
# 1. Random scenes: no NaN / Inf, colours in [0, 1]
@SETTINGS
@given(scene=scenes(), cam=cameras(), mode=st.sampled_from(MODES),
       specular=st.sampled_from(["blinn", "phong"]), cull=st.booleans(),
       precision=st.sampled_from(["float32", "float64"]),
       conventions=st.sampled_from(["textbook", "vtk"]))
def test_random_scenes_hold_the_invariants(scene, cam, mode, specular, cull, precision,
                                           conventions):
    f = render(scene, cam, mode=mode, size=(24, 18), specular=specular, cull_backfaces=cull,
               precision=precision, conventions=conventions, cache=False)
    check_frame(f, sum(len(m.faces) for m in scene.meshes))
    # coverage counts every fragment: its sum is the rasterizer's fragment count
    assert int(f.coverage.sum()) == f.stage("rasterize").counts["fragments"]


@SETTINGS
@given(scene=scenes(), cam=cameras(), mode=st.sampled_from(MODES))
def test_cached_rerender_equals_fresh_render(scene, cam, mode):
    a = render(scene, cam, mode=mode, size=(20, 16))
    scene.lights.append(DirectionalLight(direction=(0.3, -1, -0.2)))
    b = render(scene, cam, mode=mode, size=(20, 16))
    c = render(scene, cam, mode=mode, size=(20, 16), cache=False)
    check_frame(a), check_frame(b)
    assert np.array_equal(b.color, c.color)


# ---------------------------------------------------------------------------------------------
# 2. Watertight coverage: random tessellations of screen-filling surfaces
def jittered_grid(nx, ny, rng, half=1.0, jitter=0.3, flip=None):
    """A tessellated square [-half, half]^2 at z = 0: grid vertices with interior ones jittered,
    each cell split along a random diagonal. Counter-clockwise seen from +z."""
    xs, ys = np.meshgrid(np.linspace(-half, half, nx + 1), np.linspace(-half, half, ny + 1))
    cell = 2 * half / max(nx, ny)
    v = np.stack([xs, ys, np.zeros_like(xs)], -1).reshape(-1, 3)
    inner = (np.abs(v[:, 0]) < half) & (np.abs(v[:, 1]) < half)
    v[inner, :2] += rng.uniform(-jitter, jitter, (int(inner.sum()), 2)) * cell
    idx = np.arange((nx + 1) * (ny + 1)).reshape(ny + 1, nx + 1)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    flip = rng.random(len(a)) < 0.5 if flip is None else flip
    f1 = np.where(flip[:, None], np.stack([a, b, c], 1), np.stack([a, b, d], 1))
    f2 = np.where(flip[:, None], np.stack([a, c, d], 1), np.stack([b, c, d], 1))
    return v, np.concatenate([f1, f2])


def _ccw_ok(v, f):
    p = v[f]
    e1, e2 = p[:, 1, :2] - p[:, 0, :2], p[:, 2, :2] - p[:, 0, :2]
    area = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    return (area > 1e-9).all()


@SETTINGS
@given(nx=st.integers(1, 30), ny=st.integers(1, 30), seed=st.integers(0, 2**31 - 1),
       ortho=st.booleans(), tie=st.sampled_from(["top-left", "bottom-left"]),
       size=st.sampled_from([(31, 23), (40, 40), (17, 33)]))
def test_watertight_random_tessellation_of_a_screen_filling_square(nx, ny, seed, ortho, tie,
                                                                   size):
    rng = np.random.default_rng(seed)
    v, f = jittered_grid(nx, ny, rng, half=1.0)
    assume(_ccw_ok(v, f))
    tilt = rng.uniform(-40, 40)
    from explorer.scenes import rotation
    m = Mesh(v, f, material=Material())
    m.transform = rotation("x", tilt) @ rotation("y", rng.uniform(-30, 30))
    scene = Scene(meshes=[m], lights=[DirectionalLight()])
    # The square (side 2) fills the view: camera close enough that it overlaps every border.
    if ortho:
        cam = Camera.orthographic((0, 0, 3), (0, 0, 0), height=0.6)
    else:
        cam = Camera.look_at((0, 0, 1.2), (0, 0, 0), fov=25.0)
    frame = render(scene, cam, mode="zbuffer", size=size, tie_rule=tie, cache=False)
    check_frame(frame)
    cov = frame.coverage
    assert (cov == 1).all(), (f"not watertight: {int((cov == 0).sum())} holes, "
                              f"{int((cov > 1).sum())} doubly covered pixels")


@SETTINGS
@given(tess=st.integers(3, 40), rot=st.tuples(*(st.floats(0, 360),) * 3),
       offset=st.tuples(*(st.floats(-0.3, 0.3),) * 3), fov=st.floats(20.0, 120.0))
def test_watertight_sphere_seen_from_inside(tess, rot, offset, fov):
    """Inside a closed sphere every pixel's ray hits it exactly once (both windings drawn):
    coverage must be 1 everywhere, through near-plane clipping of the triangles around the eye."""
    from explorer.scenes import rotation, uv_sphere
    m = uv_sphere(radius=1.0, tessellation=tess)
    m.transform = rotation("x", rot[0]) @ rotation("y", rot[1]) @ rotation("z", rot[2])
    scene = Scene(meshes=[m], lights=[PointLight(position=(0, 0, 0))])
    eye = np.array(offset)
    cam = Camera.look_at(eye, eye + (0.2, -0.1, -1.0), fov=fov, near=0.01, far=10.0)
    frame = render(scene, cam, mode="phong", size=(32, 24), cache=False)
    check_frame(frame)
    cov = frame.coverage
    assert (cov == 1).all(), (f"{int((cov == 0).sum())} holes, {int((cov > 1).sum())} doubly "
                              f"covered pixels")


@SETTINGS
@given(n=st.integers(3, 200), seed=st.integers(0, 2**31 - 1),
       size=st.sampled_from([(31, 23), (40, 40), (64, 16)]),
       tie=st.sampled_from(["top-left", "bottom-left"]))
def test_watertight_delaunay_of_random_points(n, seed, size, tie):
    """Random points in the square plus its corners, Delaunay-triangulated: slivers, shared
    vertices of high valence, edges at every angle. Every pixel exactly once."""
    from scipy.spatial import Delaunay
    rng = np.random.default_rng(seed)
    pts = np.concatenate([[[-1, -1], [1, -1], [1, 1], [-1, 1]], rng.uniform(-1, 1, (n, 2))])
    if rng.random() < 0.5:  # snap to a coarse grid: many exactly collinear / tie cases
        pts = np.round(pts * 8) / 8
        pts = np.unique(pts, axis=0)
    tri = Delaunay(pts).simplices
    v = np.concatenate([pts, np.zeros((len(pts), 1))], axis=1)
    e1, e2 = v[tri[:, 1], :2] - v[tri[:, 0], :2], v[tri[:, 2], :2] - v[tri[:, 0], :2]
    ccw = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0] > 0
    tri = np.where(ccw[:, None], tri, tri[:, [0, 2, 1]])
    scene = Scene(meshes=[Mesh(v, tri)], lights=[])
    cam = Camera.look_at((0.05, -0.03, 0.8), (0.05, -0.03, 0), fov=25.0)  # fills even 4:1
    frame = check_frame(render(scene, cam, "zbuffer", size, tie_rule=tie, cache=False))
    cov = frame.coverage
    assert (cov == 1).all(), (f"not watertight: {int((cov == 0).sum())} holes, "
                              f"{int((cov > 1).sum())} doubly covered pixels")


@SETTINGS
@given(seed=st.integers(0, 2**31 - 1), height=st.floats(0.05, 5.0),
       pitch=st.floats(-30.0, 10.0), yaw=st.floats(0.0, 360.0),
       extent=st.sampled_from([10.0, 1e3, 1e5]), n=st.integers(1, 12))
def test_floor_to_the_horizon_is_watertight(seed, height, pitch, yaw, extent, n):
    """A huge, randomly tessellated floor under the eye, reaching behind it: triangles cross the
    near plane and project far outside the screen. No pixel may be covered twice, and every pixel
    whose ray hits the floor well inside (not within a pixel of the horizon) is covered."""
    rng = np.random.default_rng(seed)
    v, f = jittered_grid(n, n, rng, half=extent)
    v = v[:, [0, 2, 1]] * (1, 1, -1)          # into the y = 0 plane, counter-clockwise from +y
    v[:, 1] = 0.0
    scene = Scene(meshes=[Mesh(v, f)], lights=[DirectionalLight(direction=(0, -1, 0))])
    d = np.array([math.sin(math.radians(yaw)) * math.cos(math.radians(pitch)),
                  math.sin(math.radians(pitch)),
                  -math.cos(math.radians(yaw)) * math.cos(math.radians(pitch))])
    eye = np.array([0.0, height, 0.0])
    cam = Camera.look_at(eye, eye + d, fov=60.0, near=0.01, far=10 * extent)
    size = (32, 24)
    frame = check_frame(render(scene, cam, "phong", size, cache=False))
    cov = frame.coverage
    assert cov.max() <= 1, f"{int((cov > 1).sum())} doubly covered pixels"
    # rays through pixel centres: hit the floor when they point down, within the far plane
    w, h = size
    m = np.linalg.inv(cam.projection_matrix(w / h) @ cam.view_matrix())
    ys, xs = np.mgrid[0:h, 0:w] + 0.5
    pn = np.stack([xs / w * 2 - 1, 1 - ys / h * 2, np.full(xs.shape, -1.0), np.ones(xs.shape)], -1) @ m.T
    pf = np.stack([xs / w * 2 - 1, 1 - ys / h * 2, np.full(xs.shape, 1.0), np.ones(xs.shape)], -1) @ m.T
    pn, pf = pn[..., :3] / pn[..., 3:], pf[..., :3] / pf[..., 3:]
    dy = pf[..., 1] - pn[..., 1]
    t = np.where(dy < 0, -pn[..., 1] / np.where(dy < 0, dy, -1), np.inf)
    hit = pn + t[..., None] * (pf - pn)
    inside = (t < 0.9) & (np.abs(hit[..., 0]) < 0.9 * extent) & (np.abs(hit[..., 2]) < 0.9 * extent)
    from scipy.ndimage import binary_erosion
    inside = binary_erosion(inside, iterations=1)
    assert not (inside & (cov == 0)).any(), f"{int((inside & (cov == 0)).sum())} holes in the floor"


@SETTINGS
@given(scene=scenes(), cam=cameras(), k=st.integers(-6, 6), mode=st.sampled_from(MODES))
def test_random_scenes_at_extreme_scales(scene, cam, k, mode):
    """The random scene and camera scaled by 10^k (1e-6 .. 1e6): invariants hold, and the
    coverage is the same as at scale 1 up to a handful of pixels on edges."""
    s = 10.0 ** k
    a = render(scene, cam, mode, (24, 18), cache=False)
    scaled = Scene(meshes=[Mesh(m.vertices * s, m.faces, normals=m.normals, material=m.material)
                           for m in scene.meshes],
                   lights=[PointLight(np.asarray(L.position) * s, L.color, L.intensity)
                           if isinstance(L, PointLight) else L for L in scene.lights],
                   ambient=scene.ambient, background=scene.background)
    if cam.projection == "orthographic":
        c2 = Camera.orthographic(np.asarray(cam.eye) * s, np.asarray(cam.target) * s, cam.up,
                                 height=cam.height * s, near=cam.near * s, far=cam.far * s)
    else:
        c2 = Camera.look_at(np.asarray(cam.eye) * s, np.asarray(cam.target) * s, cam.up,
                            fov=cam.fov, near=cam.near * s, far=cam.far * s)
    b = check_frame(render(scaled, c2, mode, (24, 18), cache=False))
    assert int((a.coverage != b.coverage).sum()) <= 2


# ---------------------------------------------------------------------------------------------
# 3. Scale invariance and translation far from the origin
def _small_sphere_scene(tess=12):
    from explorer.scenes import uv_sphere
    m = uv_sphere(1.0, tess)
    return m, [PointLight(position=(2, 2, 3)), DirectionalLight(direction=(-1, -1, -1))]


def _scaled(s, t=(0.0, 0.0, 0.0), tess=12):
    m, ls = _small_sphere_scene(tess)
    t = np.asarray(t, dtype=np.float64)
    mesh = Mesh(m.vertices * s + t, m.faces, normals=m.normals)
    lights = [PointLight(position=np.asarray(ls[0].position) * s + t), ls[1]]
    cam = Camera.look_at(np.array((0.3, 0.4, 4.0)) * s + t, t, fov=35.0, near=0.5 * s,
                         far=50.0 * s)
    return Scene(meshes=[mesh], lights=lights), cam


@pytest.mark.parametrize("exponent", [-4, -2, 2, 4])
def test_scale_invariance_of_coverage(exponent):
    s = 10.0 ** exponent
    ref_scene, ref_cam = _scaled(1.0)
    scene, cam = _scaled(s)
    a = render(ref_scene, ref_cam, "phong", (64, 48), cache=False)
    b = check_frame(render(scene, cam, "phong", (64, 48), cache=False))
    mismatch = int((a.coverage != b.coverage).sum())
    assert mismatch == 0, f"scale {s:g}: coverage differs at {mismatch} pixels"
    # colours: same scene up to rounding (point-light attenuation is off, so shading is
    # scale-invariant too)
    assert np.abs(a.rgb8().astype(int) - b.rgb8().astype(int)).max() <= 1


@SETTINGS
@given(s=st.floats(1e-4, 1e4), tess=st.integers(4, 16))
def test_random_scale_invariance_of_coverage(s, tess):
    a = render(*_scaled(1.0, tess=tess), "zbuffer", (40, 30), cache=False)
    b = check_frame(render(*_scaled(s, tess=tess), "zbuffer", (40, 30), cache=False))
    assert int((a.coverage != b.coverage).sum()) == 0


def test_translation_far_from_the_origin_is_bounded(capsys):
    """The same scene and camera moved 1e6 away: differences bounded, and reported."""
    a = render(*_scaled(1.0), "phong", (64, 48), cache=False)
    report = []
    for t in [(1e6, 0, 0), (1e6, -1e6, 1e6)]:
        b = check_frame(render(*_scaled(1.0, t), "phong", (64, 48), cache=False))
        cov = int((a.coverage != b.coverage).sum())
        d = np.abs(a.rgb8().astype(int) - b.rgb8().astype(int))
        both = (a.face >= 0) & (b.face >= 0)
        dz = float(np.abs(a.depth - b.depth)[both].max())
        report.append(f"translated by {t}: coverage differs at {cov} px of {a.coverage.size}, "
                      f"colour max {int(d.max())} levels, depth max {dz:.2e}")
        assert cov <= 0.01 * (a.face >= 0).sum()
        assert d[both].max() <= 2
        assert dz < 1e-6
    with capsys.disabled():
        print("\n" + "\n".join(report))


# ---------------------------------------------------------------------------------------------
# 4. Depth precision at far/near up to 1e7
def test_depth_precision_at_huge_far_near_ratios():
    """Measured: two slanted planes 1e-4 apart (relative) never z-fight in the engine up to
    far/near = 1e7, while float32 / 24-bit depth buffers collapse (reported, not asserted)."""
    from explorer.bench.depth import depth_precision

    rows = depth_precision({"depth": {"ratios": (1e1, 1e4, 1e7), "size": (40, 40)}}, print)
    for r in rows:
        assert r["zfight_share"]["engine"] == 0.0, r
        assert r["distinct_levels"]["float64"] == r["slant_pixels"], r
    assert rows[-1]["zfight_share"]["float32"] > 0.5  # the float32 buffer does fight there
    assert rows[0]["zfight_share"]["float32"] == 0.0


# ---------------------------------------------------------------------------------------------
# 5. From 0 to 1e6 triangles
def test_zero_triangles_is_a_clear_error_and_invisible_triangles_give_background():
    with pytest.raises(ValueError, match="empty"):
        Mesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=int))
    with pytest.raises(ValueError, match="empty"):
        Mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.zeros((0, 3), dtype=int))
    # a scene whose only triangle is entirely behind the eye: nothing drawn, no crash
    m = Mesh([[0, 0, 5], [1, 0, 5], [0, 1, 5]], [[0, 1, 2]])
    cam = Camera.look_at((0, 0, 2), (0, 0, 0))
    for mode in MODES:
        f = check_frame(render(Scene(meshes=[m], lights=[DirectionalLight()]), cam, mode,
                               (16, 16), cache=False))
        assert (f.face == -1).all() and (f.coverage == 0).all()
        assert (f.color == 0).all()


@pytest.mark.parametrize("n", [1, 10, 1000, 100_000, 1_000_000])
def test_many_tiny_random_triangles(n):
    rng = np.random.default_rng(n)
    c = rng.uniform(-1, 1, (n, 1, 3))
    v = (c + rng.normal(0, 0.02, (n, 3, 3))).reshape(-1, 3)
    f = np.arange(3 * n).reshape(n, 3)
    scene = Scene(meshes=[Mesh(v, f)], lights=[PointLight(position=(0, 0, 3))])
    cam = Camera.look_at((0, 0, 4), (0, 0, 0), fov=40)
    size = (32, 24) if n >= 100_000 else (48, 36)
    frame = check_frame(render(scene, cam, "phong", size, cache=False), n)
    assert frame.stage("vertex").counts["faces"] == n


# ---------------------------------------------------------------------------------------------
# 6. Hand-made worst cases
QUAD_CAM = Camera.look_at((0, 0, 3), (0, 0, 0), fov=60)


def _quad(normals=None, z=0.0):
    v = [[-1, -1, z], [1, -1, z], [1, 1, z], [-1, 1, z]]
    return Mesh(v, [[0, 1, 2], [0, 2, 3]], normals=normals)


@pytest.mark.parametrize("mode", MODES)
def test_zero_length_normals(mode):
    m = _quad(normals=np.zeros((4, 3)))
    m2 = _quad(normals=[[0, 0, 1], [0, 0, -1], [0, 0, 1], [0, 0, -1]])  # interpolate to 0
    for mesh in (m, m2):
        scene = Scene(meshes=[mesh], lights=[PointLight(position=(0, 0, 1)),
                                             DirectionalLight()])
        for spec in ("blinn", "phong"):
            check_frame(render(scene, QUAD_CAM, mode, (21, 21), specular=spec, cache=False))


@pytest.mark.parametrize("mode", ["flat", "gouraud", "phong"])
@pytest.mark.parametrize("spec", ["blinn", "phong"])
def test_light_exactly_at_the_surface_point(mode, spec):
    # the quad's vertex (1, 1, 0), its centre (0, 0, 0) — a pixel centre with an odd size — and
    # a point on the surface exactly where a pixel centre lands
    for pos in [(0.0, 0.0, 0.0), (1.0, 1.0, 0.0), (-1.0, -1.0, 0.0)]:
        for n in (0.0, 1.0, 32.0):
            scene = Scene(meshes=[_quad()], lights=[PointLight(position=pos)])
            scene.meshes[0].material = Material(ks=1.0, n=n)
            check_frame(render(scene, QUAD_CAM, mode, (21, 21), specular=spec, cache=False))
            check_frame(render(scene, QUAD_CAM, mode, (21, 21), specular=spec,
                               precision="float32", cache=False))


def test_eye_exactly_at_the_surface_point_is_harmless():
    # orthographic camera with the quad AT the near plane distance; and a view vector of 0
    scene = Scene(meshes=[_quad()], lights=[PointLight(position=(0, 0, 3))])
    cam = Camera.look_at((0, 0, 3), (0, 0, 0), fov=60, near=3.0 - 1e-9, far=10)
    check_frame(render(scene, cam, "phong", (21, 21), cache=False))


@pytest.mark.parametrize("mode", MODES)
def test_degenerate_and_sliver_triangles(mode):
    v = np.array([
        [0, 0, 0], [0, 0, 0], [0, 0, 0],                    # a point
        [-1, 0, 0], [0, 0, 0], [1, 0, 0],                   # collinear
        [-1, -1, 0], [1, 1, 0], [1, 1 + 1e-9, 0],           # needle across the screen
        [-1, 0.5, 0], [1, 0.5 + 1e-7, 0], [1, 0.5, 0],      # sub-pixel-thin sliver
        [-5e3, -1, 0], [5e3, -1, 0], [0, -1 + 1e-5, 0],     # huge sliver far off-screen sides
        [0.3, 0.3, 0], [0.3 + 1e-12, 0.3, 0], [0.3, 0.3 + 1e-12, 0],  # microscopic
    ], dtype=float)
    f = np.arange(len(v)).reshape(-1, 3)
    f = np.concatenate([f, [[6, 6, 7], [0, 0, 0]]])          # repeated indices
    scene = Scene(meshes=[Mesh(v, f)], lights=[DirectionalLight(), PointLight((0, 0, 0))])
    frame = check_frame(render(scene, QUAD_CAM, mode, (33, 25), cache=False), len(f))
    # the collinear and point triangles cover nothing
    assert not np.isin(frame.face, [0, 1, 6]).any()


def _ray_cast_triangle(tri, cam, size):
    """(H, W) bool: pixel centres whose ray hits the triangle in front of the near plane."""
    w, h = size
    m = cam.projection_matrix(w / h) @ cam.view_matrix()
    inv = np.linalg.inv(m)
    ys, xs = np.mgrid[0:h, 0:w] + 0.5
    xn, yn = xs / w * 2 - 1, 1 - ys / h * 2
    pts = []
    for zn in (-1.0, 1.0):
        p = np.stack([xn, yn, np.full_like(xn, zn), np.ones_like(xn)], -1) @ inv.T
        pts.append(p[..., :3] / p[..., 3:])
    o, d = pts[0], pts[1] - pts[0]
    a, b, c = (np.asarray(p, dtype=float) for p in tri)
    e1, e2 = b - a, c - a
    pv = np.cross(d, e2)
    det = pv @ e1
    with np.errstate(divide="ignore", invalid="ignore"):
        s = o - a
        u = np.einsum("hwk,hwk->hw", s, pv) / det
        qv = np.cross(s, e1)
        v = np.einsum("hwk,hwk->hw", d, qv) / det
        t = (qv @ e2) / det
    return (u >= 0) & (v >= 0) & (u + v <= 1) & (t >= 0) & (t <= 1)


@pytest.mark.parametrize("case", range(6))
def test_triangles_crossing_the_near_plane_never_wrap_around(case):
    """A triangle with vertices behind the eye covers exactly the pixels whose ray hits its part
    in front of the near plane (up to one pixel along its edges) — no wrap-around."""
    rng = np.random.default_rng(case)
    cam = Camera.look_at((0, 0, 0), (0, 0, -1), fov=70, near=0.1, far=50)
    size = (40, 30)
    for _ in range(20):
        front = rng.uniform([-3, -3, -6], [3, 3, -0.5], (1, 3))
        back = rng.uniform([-3, -3, 0.2], [3, 3, 4], (2, 3))
        tri = np.concatenate([front, back]) if case % 2 == 0 else \
            np.concatenate([rng.uniform([-3, -3, -6], [3, 3, -0.5], (2, 3)), back[:1]])
        for winding in ([0, 1, 2], [0, 2, 1]):
            scene = Scene(meshes=[Mesh(tri, [winding])], lights=[DirectionalLight()])
            f = check_frame(render(scene, cam, "zbuffer", size, cache=False), 1)
            truth = _ray_cast_triangle(tri[winding], cam, size)
            got = f.coverage > 0
            from scipy.ndimage import binary_dilation
            grown = binary_dilation(truth, iterations=1)
            assert not (got & ~grown).any(), "pixels covered where the triangle is not: wrap-around"
            shrunk = ~binary_dilation(~truth, iterations=1)
            assert not (shrunk & ~got).any(), "pixels missed well inside the triangle"


def test_triangle_entirely_behind_the_eye_covers_nothing():
    cam = Camera.look_at((0, 0, 0), (0, 0, -1), fov=90, near=0.1, far=50)
    for tri in ([[-1, -1, 1], [1, -1, 1], [0, 1, 1]],
                [[-100, -100, 0.05], [100, -100, 0.05], [0, 100, 0.05]],  # between eye and near
                [[-1, -1, 1e-12], [1, -1, 0], [0, 1, 1e-300]]):           # in the eye's plane
        for w in ([0, 1, 2], [0, 2, 1]):
            scene = Scene(meshes=[Mesh(tri, [w])], lights=[DirectionalLight()])
            f = check_frame(render(scene, cam, "phong", (16, 12), cache=False), 1)
            assert (f.coverage == 0).all()


def test_triangle_through_the_eye_point():
    cam = Camera.look_at((0, 0, 0), (0, 0, -1), fov=90, near=0.1, far=50)
    tri = [[0, 0, 0], [1, -1, -2], [-1, -1, -2]]  # one vertex exactly at the eye
    f = check_frame(render(Scene(meshes=[Mesh(tri, [[0, 1, 2]])], lights=[DirectionalLight()]),
                           cam, "phong", (16, 12), cache=False), 1)
    assert f.coverage.max() <= 1


@pytest.mark.parametrize("mode", MODES)
def test_huge_coordinates_and_guard_band(mode):
    """A triangle whose vertices project far outside the screen (guard-band clipping) still
    covers the screen exactly once."""
    cam = Camera.look_at((0, 0, 1), (0, 0, 0), fov=30, near=0.01, far=10)
    tri = [[-1e5, -1e5, 0], [1e5, -1e5, 0], [0, 1e5, 0]]
    f = check_frame(render(Scene(meshes=[Mesh(tri, [[0, 1, 2]])], lights=[DirectionalLight()]),
                           cam, mode, (24, 16), cache=False), 1)
    assert (f.coverage == 1).all()


def test_bench_depth_and_analytic_never_nan():
    from explorer.reference.analytic import true_sphere
    scene = Scene(meshes=[_quad()], lights=[PointLight(position=(0, 0, 1)), DirectionalLight()])
    t = true_sphere((0, 0, 0), 1.0, scene, Camera.look_at((0, 0, 0.5), (0, 0, -1)), (16, 12),
                    samples=2)
    assert np.isfinite(t.color).all() and np.isfinite(t.depth).all()


# ---------------------------------------------------------------------------------------------
# Regressions: minimal reproductions of failures the stress suite found.
@pytest.mark.parametrize("mode", ["gouraud", "phong"])
def test_regression_attenuated_point_light_at_the_surface_point(mode):
    """gouraud: the light at a vertex; phong: the light at the surface point of the centre pixel
    (orthographic camera straight down at the light). Found by test_cached_rerender_..."""
    if mode == "gouraud":
        v = np.array([[0, 0, 0], [1, 0, 0], [0, 0, 1], [0.5, 0, -0.5]], float)
        faces = [[0, 1, 2], [0, 2, 3]]
    else:
        v = np.array([[-1, 0, -1], [1, 0, -1], [1, 0, 1], [-1, 0, 1]], float)
        faces = [[0, 2, 1], [0, 3, 2]]
    m = Mesh(v, faces, material=Material(ks=1.0, n=0.0))
    light = PointLight(position=(0, 0, 0), attenuation=(0, 0, 1))
    cam = Camera.orthographic((0, 3, 0), (0, 0, 0), up=(1, 0, 0), height=1.0)
    check_frame(render(Scene(meshes=[m], lights=[light]), cam, mode, (21, 21), cache=False))
