"""Rasterization, clipping and depth: invariants that catch real bugs."""
import numpy as np
import pytest

from explorer.scenes import build_scene, cube_mesh, icosphere, quad_mesh, translation
from pipeline import Camera, DirectionalLight, Material, Mesh, PointLight, Scene, render
from pipeline.project import RasterTriangles, bounding_boxes, signed_area2
from pipeline.fast.spans import rasterize
from pipeline.rasterize import rasterize_bbox
from slow_reference import slow_render

RULES = ("top-left", "bottom-left")


def reprojection_error(frame, cam, mask):
    """Pixels between where each world position projects and its pixel centre (max)."""
    W, H = frame.size
    p = np.concatenate([frame.position[mask], np.ones((mask.sum(), 1))], axis=1)
    c = p @ (cam.projection_matrix(W / H) @ cam.view_matrix()).T
    x = (c[:, 0] / c[:, 3] + 1) * W / 2
    y = (c[:, 1] / c[:, 3] + 1) * H / 2
    rows, cols = np.nonzero(mask)
    return max(np.abs(x - (cols + 0.5)).max(), np.abs(y - (H - 1 - rows + 0.5)).max())


def ortho_camera(height=2.0):
    return Camera.orthographic((0, 0, 5), (0, 0, 0), height=height, near=1, far=10)


def grid_mesh(n, jitter, rng, extent=1.0, lattice=None):
    """A screen-filling (extent > view) grid of n x n cells with jittered interior vertices and
    random diagonals: a random tessellation with many shared edges. With ``lattice`` the
    vertices snap to that spacing (pixel centres), which makes pixel centres lie exactly on
    edges — the tie rule's job."""
    xs = np.linspace(-extent, extent, n + 1)
    X, Y = np.meshgrid(xs, xs, indexing="ij")
    step = 2 * extent / n
    inner = np.zeros_like(X, dtype=bool)
    inner[1:-1, 1:-1] = True
    X = X + inner * rng.uniform(-jitter, jitter, X.shape) * step
    Y = Y + inner * rng.uniform(-jitter, jitter, Y.shape) * step
    if lattice is not None:
        X, Y = np.round(X / lattice) * lattice, np.round(Y / lattice) * lattice
    verts = np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], axis=1)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    flip = rng.random(a.shape) < 0.5
    t1 = np.where(flip[..., None], np.stack([a, b, c], -1), np.stack([a, b, d], -1))
    t2 = np.where(flip[..., None], np.stack([a, c, d], -1), np.stack([b, c, d], -1))
    faces = np.concatenate([t1.reshape(-1, 3), t2.reshape(-1, 3)])
    return Mesh(verts, faces, normals=np.tile([0, 0, 1.0], (len(verts), 1)))


def use_strategy(name, monkeypatch):
    """Rasterize every triangle by one strategy: of the NumPy fast path, ``rasterize_rows``
    (whatever the triangle's height or the piece's size) or ``rasterize_spans`` — or the
    compiled kernels (``pipeline.fast.compiled.raster``)."""
    from pipeline.fast import spans as R
    monkeypatch.setenv("PIPELINE_BACKEND", "compiled" if name == "compiled" else "numpy")
    if name == "rows":
        monkeypatch.setattr(R, "ROWS_MIN_TRIANGLES", 0)
        monkeypatch.setattr(R, "ROWS_MAX", 1 << 20)
    elif name == "spans":
        monkeypatch.setattr(R, "ROWS_MIN_TRIANGLES", 1 << 62)
    return name


@pytest.fixture(params=["rows", "spans", "compiled"])
def strategy(request, monkeypatch):
    """A test's renders rasterized by each strategy in turn (``use_strategy``)."""
    return use_strategy(request.param, monkeypatch)


@pytest.fixture(params=["rows", "spans"])
def numpy_strategy(request, monkeypatch):
    """``strategy`` for tests of the NumPy rasterizer's functions themselves."""
    return use_strategy(request.param, monkeypatch)


@pytest.mark.parametrize("rule", RULES)
def test_two_triangles_tile_the_screen_exactly_once(rule, strategy):
    # Ortho view of [-1, 1]^2 onto 64x64: the shared diagonal passes exactly through the pixel
    # centres (i + .5, i + .5), so every diagonal pixel is a tie that the rule must decide.
    scene = Scene([quad_mesh(2.0)], [DirectionalLight()])
    f = render(scene, ortho_camera(), "zbuffer", (64, 64), tie_rule=rule)
    assert (f.coverage == 1).all()
    # The diagonal is a LEFT edge of the lower-right triangle (face 0): both rules give it the
    # tie pixels.
    diag = f.face[np.arange(64)[::-1], np.arange(64)]
    assert (diag == 0).all()


def test_tie_rules_differ_on_a_horizontal_shared_edge(strategy):
    # Two rectangles sharing the edge y = 0, which at height 63 falls exactly on the centres of
    # the middle row (31.5 px). Top-left gives that row to the lower rectangle (whose TOP edge it
    # is), bottom-left to the upper one (its BOTTOM edge).
    lower = Mesh([[-2, -1, 0], [2, -1, 0], [2, 0, 0], [-2, 0, 0]], [[0, 1, 2], [0, 2, 3]])
    upper = Mesh([[-2, 0, 0], [2, 0, 0], [2, 1, 0], [-2, 1, 0]], [[0, 1, 2], [0, 2, 3]])
    scene = Scene([lower, upper], [])
    for rule, owner in (("top-left", 0), ("bottom-left", 1)):
        f = render(scene, ortho_camera(), "zbuffer", (64, 63), tie_rule=rule)
        assert (f.coverage == 1).all()
        assert (f.mesh[31] == owner).all(), rule      # row 31 from the top = GL row 31
        assert (f.mesh[:31] == 1).all() and (f.mesh[32:] == 0).all()


def test_without_a_tie_rule_shared_edges_are_double_covered():
    scene = Scene([quad_mesh(2.0)], [])
    both = {"owns_edge": lambda dx, dy: np.ones(np.shape(dx), dtype=bool)}
    f = render(scene, ortho_camera(), "zbuffer", (64, 64), overrides=both)
    assert (f.coverage == 2).sum() == 64  # exactly the diagonal
    none = {"owns_edge": lambda dx, dy: np.zeros(np.shape(dx), dtype=bool)}
    f = render(scene, ortho_camera(), "zbuffer", (64, 64), overrides=none)
    assert (f.coverage == 0).sum() == 64


@pytest.mark.parametrize("rule", RULES)
@pytest.mark.parametrize("seed", range(4))
def test_random_tessellations_are_watertight(rule, seed, strategy):
    rng = np.random.default_rng(seed)
    # Half the cases put every vertex on the pixel-centre lattice (1/32 of the half-extent at
    # 64 px = 1 pixel, offset so centres coincide): maximal ties.
    lattice = (2.0 / 64) if seed % 2 else None
    mesh = grid_mesh(12, 0.2, rng, extent=2.5, lattice=lattice)  # 0.2: never folds
    if lattice is not None:  # shift so lattice points are pixel centres
        mesh.vertices = mesh.vertices + [1 / 64, 1 / 64, 0]
    scene = Scene([mesh], [])
    for cam in (ortho_camera(), Camera.look_at((0.3, 0.2, 3), (0, 0, 0), fov=50)):
        f = render(scene, cam, "minimal", (64, 64), tie_rule=rule)
        # Pixels covered by the surface (its image fills the screen): exactly once each.
        assert (f.coverage == 1).all(), np.unique(f.coverage, return_counts=True)


@pytest.mark.parametrize("rule", RULES)
def test_closed_convex_mesh_covers_each_pixel_zero_or_two_times(rule, strategy):
    # Front and back: every pixel inside the silhouette gets exactly two fragments. On the
    # silhouette the front and back triangles share an edge from the same side, so they own it
    # together: 2 or 0, never 1.
    scene = Scene([icosphere(1.0, 2)], [])
    cam = Camera.look_at((0.4, 0.3, 3.2), (0, 0, 0), fov=45)
    f = render(scene, cam, "minimal", (96, 80), tie_rule=rule)
    values = set(np.unique(f.coverage).tolist())
    assert values == {0, 2}
    assert (f.coverage == 2).sum() > 1500


def test_coverage_counts_the_faces_hierarchical_z_rejected():
    """The coverage is counted when first read, from every kept face: with the z test most
    back faces of a fine sphere are never drawn (hierarchical z, on the NumPy fast path), yet
    each interior pixel still counts its two fragments — the minimal pipeline's coverage,
    which draws them all."""
    scene = Scene([icosphere(1.0, 5)], [])
    cam = Camera.look_at((0.4, 0.3, 3.2), (0, 0, 0), fov=45)
    z = render(scene, cam, "zbuffer", (384, 320), cache=False, backend="numpy")
    assert z.stage("rasterize").counts["hidden_z_rejected"] > 5000
    assert z.depth_out.drawn_coverage is None          # not counted while drawing
    m = render(scene, cam, "minimal", (384, 320), cache=False)
    assert m.stage("rasterize").counts["hidden_z_rejected"] == 0
    np.testing.assert_array_equal(z.coverage, m.coverage)
    assert set(np.unique(z.coverage).tolist()) == {0, 2}


@pytest.mark.parametrize("rule", RULES)
def test_fast_rasterizer_equals_readable_one(rule, numpy_strategy):
    rng = np.random.default_rng(7)
    size = (53, 41)
    n = 300
    X = rng.integers(-20 * 256, 70 * 256, (n, 3))
    Y = rng.integers(-20 * 256, 60 * 256, (n, 3))
    # Some triangles on the pixel-centre lattice so that ties happen.
    X[:100] = X[:100] // 256 * 256
    Y[:100] = Y[:100] // 256 * 256
    area = signed_area2(X, Y)
    keep = area != 0
    tris = RasterTriangles(X[keep], Y[keep], rng.random((keep.sum(), 3)),
                           np.ones((keep.sum(), 3)), np.arange(keep.sum()), area[keep],
                           X[keep] + rng.uniform(-0.5, 0.5, (keep.sum(), 3)),
                           Y[keep] + rng.uniform(-0.5, 0.5, (keep.sum(), 3)))
    fast = rasterize(tris, size, rule)
    slow = rasterize_bbox(tris, size, rule)
    a = np.lexsort((fast.pix, fast.tri))
    b = np.lexsort((slow.pix, slow.tri))
    assert len(fast.pix) == len(slow.pix) > 1000
    np.testing.assert_array_equal(fast.pix[a], slow.pix[b])
    np.testing.assert_array_equal(fast.tri[a], slow.tri[b])
    np.testing.assert_allclose(fast.z[a], slow.z[b], atol=1e-12)


def test_minimal_shows_last_drawn_zbuffer_shows_nearest():
    near, far = quad_mesh(1.0), quad_mesh(1.0)
    near.transform = translation((0.2, 0, 0.5))
    far.transform = translation((-0.2, 0, -0.5))
    near.material, far.material = Material(color=(1, 0, 0)), Material(color=(0, 0, 1))
    scene = Scene([near, far], [])                     # the near one is drawn FIRST
    cam = Camera.look_at((0, 0, 4), (0, 0, 0))
    m = render(scene, cam, "minimal", (64, 64))
    z = render(scene, cam, "zbuffer", (64, 64))
    both = m.coverage == 2
    assert both.sum() > 100
    assert (m.mesh[both] == 1).all()                   # last drawn (far, blue) wins
    assert (z.mesh[both] == 0).all()                   # nearest (red) wins
    assert np.allclose(m.color[both], (0, 0, 1)) and np.allclose(z.color[both], (1, 0, 0))
    # Story of an overlap pixel: two fragments, the verdicts say why.
    y, x = np.argwhere(both)[0]
    story = z.explain(x, y)
    assert [f["face"] for f in story.fragments] == [0, 0 + 2] or len(story.fragments) == 2
    assert "passed" in story.fragments[0]["verdict"] and "VISIBLE" in story.fragments[0]["verdict"]
    assert "failed depth test" in story.fragments[1]["verdict"]
    mstory = m.explain(x, y)
    assert "VISIBLE" in mstory.fragments[-1]["verdict"]


@pytest.mark.parametrize("mode", ["zbuffer", "minimal", "phong"])
@pytest.mark.parametrize("specular", ["blinn", "phong"])
def test_engine_matches_slow_per_pixel_reference(mode, specular):
    mesh = icosphere(1.0, 1)
    mesh.material = Material(color=(0.8, 0.5, 0.3), ka=0.2, kd=0.6, ks=0.5, n=8)
    box = cube_mesh(0.8)
    box.transform = translation((0.6, 0.3, 0.4))
    scene = Scene([mesh, box], [PointLight((2, 3, 4), color=(1, 0.9, 0.8)),
                                DirectionalLight((-1, -0.5, -1), intensity=0.5)],
                  ambient=(0.5, 0.6, 0.7), background=(0.1, 0.2, 0.3))
    cam = Camera.look_at((0.5, 1.0, 3.5), (0, 0, 0), fov=40)
    size = (22, 18)
    face, color, coverage = slow_render(scene, cam, size, mode, specular)
    f = render(scene, cam, mode, size, specular=specular)
    np.testing.assert_array_equal(f.coverage, coverage)
    np.testing.assert_array_equal(f.face, face)
    np.testing.assert_allclose(f.color, color, atol=1e-9)


def test_triangle_crossing_the_near_plane_does_not_wrap():
    # A floor y = -1 from behind the eye (z = +20) to far ahead (z = -60). Its vertices behind
    # the eye project to the wrong side if not clipped first.
    floor = Mesh([[-30, -1, 20], [30, -1, 20], [0, -1, -60]], [[0, 1, 2]],
                 normals=[[0, 1, 0]] * 3)
    scene = Scene([floor], [DirectionalLight((0, -1, 0))])
    cam = Camera.look_at((0, 0, 5), (0, 0, 0), fov=60, near=0.5, far=100)
    W, H = 80, 60
    f = render(scene, cam, "phong", (W, H))
    assert f.triangles["clipped"][0]
    for buf in (f.color, f.depth, f.bary, f.normal, f.position):
        assert np.isfinite(buf).all()
    # Exact answer by ray casting: the ray through a pixel centre hits y = -1 iff it points
    # down; the hit point must be the Frame's position there.
    rows, cols = np.mgrid[0:H, 0:W]
    t = np.tan(np.radians(30))
    dx = ((cols + 0.5) / W * 2 - 1) * t * W / H
    dy = (1 - (rows + 0.5) / H * 2) * t
    down = dy < -1e-9
    s = np.where(down, -1 / np.where(down, dy, -1), 0)          # eye at y = 0: reach y = -1
    hit = np.stack([dx * s, -np.ones_like(s), 5 - s], -1)
    inside = down & (np.abs(hit[..., 0]) < 30 * (hit[..., 2] + 60) / 80 - 1e-6)
    inside &= (s * np.sqrt(1 + dx ** 2 + dy ** 2) < 100)
    covered = f.face >= 0
    # Up to pixels within a hair of the horizon / far plane, coverage is exactly the ray test.
    assert (covered & ~down).sum() == 0
    assert (covered != inside).sum() <= W
    # Positions lie on the floor and project back onto their pixel centres (up to the 1/256 px
    # vertex snapping, which is amplified towards the horizon).
    np.testing.assert_allclose(f.position[covered][:, 1], -1.0, atol=1e-9)
    assert reprojection_error(f, cam, covered) < 0.02


def test_triangle_behind_the_eye_is_rejected():
    behind = Mesh([[-1, -1, 6], [1, -1, 6], [0, 1, 6]], [[0, 1, 2]])
    scene = Scene([behind], [DirectionalLight()])
    f = render(scene, Camera.look_at((0, 0, 5), (0, 0, 0)), "phong", (32, 32))
    assert f.triangles["offscreen"][0]
    assert (f.coverage == 0).all() and (f.face == -1).all()
    assert f.stage("rasterize").counts["rasterized"] == 0


def test_perspective_correct_barycentrics_match_closed_form():
    # A plane tilted away from the camera; the world position from the Frame's barycentrics
    # must be where the pixel's ray meets the plane. Screen-linear barycentrics would miss.
    quad = quad_mesh(2.0)
    quad.transform = np.array([[1, 0, 0, 0], [0, np.cos(1.2), -np.sin(1.2), 0],
                               [0, np.sin(1.2), np.cos(1.2), 0], [0, 0, 0, 1.0]])
    scene = Scene([quad], [DirectionalLight()])
    W, H = 64, 64
    cam = Camera.look_at((0, 0, 3), (0, 0, 0), fov=60)
    f = render(scene, cam, "phong", (W, H))
    rows, cols = np.mgrid[0:H, 0:W]
    t = np.tan(np.radians(30))
    d = np.stack([((cols + 0.5) / W * 2 - 1) * t, (1 - (rows + 0.5) / H * 2) * t,
                  -np.ones(rows.shape)], -1)
    nrm = quad.transform[:3, :3] @ [0, 0, 1]
    eye = np.array([0, 0, 3.0])
    s = -(eye @ nrm) / (d @ nrm)
    hit = eye + s[..., None] * d
    cov = f.face >= 0
    assert cov.sum() > 500
    np.testing.assert_allclose(f.position[cov] @ nrm, 0.0, atol=1e-12)    # on the plane
    np.testing.assert_allclose(f.position[cov], hit[cov], atol=2e-3)      # = the ray's hit
    assert reprojection_error(f, cam, cov) < 0.01
    np.testing.assert_allclose(f.bary[cov].sum(axis=1), 1.0, atol=1e-12)
    # The check has teeth: screen-space (affine) interpolation is off by far more.
    g = render(scene, cam, "phong", (W, H),
               overrides={"perspective_barycentrics": lambda lam, inv_w: lam})
    assert np.abs(g.position[cov] - hit[cov]).max() > 0.05


def test_depth_is_window_depth_of_the_plane():
    # A plane at distance 4 facing the camera: z_ndc = (f + n)/(f - n) - 2 f n / ((f - n) d).
    near, far, dist = 0.5, 20.0, 4.0
    scene = Scene([quad_mesh(4.0)], [])
    cam = Camera.look_at((0, 0, dist), (0, 0, 0), near=near, far=far)
    f = render(scene, cam, "zbuffer", (40, 30))
    z_ndc = (far + near) / (far - near) - 2 * far * near / ((far - near) * dist)
    cov = f.face >= 0
    assert cov.all()
    np.testing.assert_allclose(f.depth, (z_ndc + 1) / 2, atol=1e-12)
    empty = render(Scene([quad_mesh(0.1)], []), cam, "zbuffer", (40, 30))
    assert (empty.depth[empty.face < 0] == 1.0).all()


def test_culling_and_offscreen_never_reach_the_rasterizer():
    scene, cam = build_scene("sphere", tessellation=24)
    a = render(scene, cam, "phong", (96, 96), cache=False)
    b = render(scene, cam, "phong", (96, 96), cull_backfaces=True, cache=False)
    assert b.stage("rasterize").counts["culled"] > 0.4 * len(b.triangles["culled"])
    ca = a.stage("rasterize").counts      # without culling, hierarchical z rejects back faces
    assert b.stage("rasterize").counts["rasterized"] < 0.6 * (ca["rasterized"]
                                                              + ca["hidden_z_rejected"])
    np.testing.assert_array_equal(a.face, b.face)   # culling removes only hidden faces here
    assert (b.coverage <= 1).all() and (a.coverage.max() == 2)
    # Everything to the side of the view: all off-screen.
    side, cam2 = build_scene("sphere", tessellation=8, eye=(0, 0, 4))
    side.meshes[0].transform = translation((10, 0, 0))
    c = render(side, cam2, "phong", (32, 32))
    assert c.triangles["offscreen"].all() and c.stage("rasterize").counts["rasterized"] == 0


@pytest.mark.parametrize("scene_name", ["overlap", "torus", "near-plane"])
def test_fast_interpolation_equals_the_substituted_path(scene_name):
    # The default (fast, component-major) interpolation against the readable path that a
    # substituted perspective_barycentrics switches to: same G-buffer, clipped sub-triangles
    # (near-plane) included.
    from pipeline import rasterize as rz

    if scene_name == "near-plane":
        floor = Mesh([[-30, -1, 20], [30, -1, 20], [0, -1, -60]], [[0, 1, 2]],
                     normals=[[0, 1, 0], [0.3, 0.95, 0], [0, 0.95, 0.3]])
        scene, cam = Scene([floor], [DirectionalLight()]), Camera.look_at((0, 0, 5), (0, 0, 0))
    else:
        scene, cam = build_scene(scene_name)
    fast = render(scene, cam, "phong", (96, 80), cache=False)
    slow = render(scene, cam, "phong", (96, 80), cache=False,
                  overrides={"perspective_barycentrics": rz.perspective_barycentrics})
    if scene_name == "near-plane":
        assert fast.triangles["clipped"].all()
    np.testing.assert_array_equal(fast.face, slow.face)
    np.testing.assert_array_equal(fast.front, slow.front)
    for name in ("bary", "depth", "position", "normal", "color"):
        np.testing.assert_allclose(getattr(fast, name), getattr(slow, name), atol=1e-10,
                                   err_msg=name)


# --- the fast paths: each checked against the readable one -------------------------------------
def _fragment_set(f):
    order = np.lexsort((f.pix, f.tri))
    return f.pix[order], f.tri[order], f.z[order]


@pytest.mark.parametrize("rule", RULES)
def test_row_and_span_strategies_equal_the_readable_rasterizer(rule, monkeypatch):
    """Short triangles (rows strategy), tall ones (spans), ones crossing the image border,
    clockwise and counter-clockwise, many with vertices on the pixel-centre lattice so that
    ties decide."""
    from pipeline.fast import spans as R
    monkeypatch.setattr(R, "ROWS_MIN_TRIANGLES", 0)   # the rows strategy for this small set
    rng = np.random.default_rng(11)
    size = (47, 61)
    n = 3000
    centre = rng.integers(-2 * 256, 49 * 256, (n, 1, 2))
    spread = np.where(rng.random((n, 1, 1)) < 0.8, 3 * 256, 30 * 256)   # mostly small
    V = centre + rng.integers(-1, 2, (n, 3, 2)) * rng.integers(0, spread + 1, (n, 3, 2))
    V[: n // 2] = V[: n // 2] // 256 * 256                                # on pixel centres
    X, Y = V[..., 0], V[..., 1]
    area = signed_area2(X, Y)
    keep = area != 0
    X, Y, area = X[keep], Y[keep], area[keep]
    m = len(X)
    tris = RasterTriangles(X, Y, rng.random((m, 3)), None, np.arange(m), area,
                           X + rng.uniform(-0.5, 0.5, (m, 3)), Y + rng.uniform(-0.5, 0.5, (m, 3)))
    _, _, j0, j1 = bounding_boxes(tris)
    rows = np.minimum(j1, size[1] - 1) - np.maximum(j0, 0) + 1
    border = (bounding_boxes(tris)[0] < 0) & (rows > 0)
    assert (rows > R.ROWS_MAX).sum() > 100 and border.sum() > 100 and (area < 0).sum() > m / 3
    slow = _fragment_set(rasterize_bbox(tris, size, rule))
    fast = _fragment_set(rasterize(tris, size, rule))
    assert len(slow[0]) > 20000
    for a, b in zip(fast[:2], slow[:2]):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(fast[2], slow[2], atol=1e-12)
    # Both strategies evaluate depth with the same expression: bit-identical.
    spans = _fragment_set(R.rasterize_spans(tris, size, rule))
    for a, b in zip(fast, spans):
        np.testing.assert_array_equal(a, b)


def _buffers(frame):
    return {"color": frame.color, "depth": frame.depth, "face": frame.face,
            "coverage": frame.coverage, "bary": frame.bary, "normal": frame.normal,
            "position": frame.position}


@pytest.mark.parametrize("scene_name,kw,conventions,size,share", [
    ("sphere", {}, "textbook", (120, 90), 0.35),
    # big: coarse tiles reject. The UV sphere seen along its axis (its bands drawn front to back,
    # so the back faces come last); the catalog's sphere is seen from the side.
    ("sphere-pole-on", {"tessellation": 10}, "textbook", (400, 300), 0.15),
    ("overlap", {}, "vtk", (120, 90), 0.2),
    ("torus", {}, "textbook", (120, 90), 0.1)])
def test_hierarchical_z_changes_no_buffer(monkeypatch, scene_name, kw, conventions, size, share):
    """Back faces drawn last and rejected behind the tiles' depth (the NumPy fast path): the
    same frame, exactly, and the overdraw still counts the rejected triangles' fragments."""
    from pipeline.fast import raster as R
    monkeypatch.setenv("PIPELINE_BACKEND", "numpy")
    if scene_name == "sphere-pole-on":
        from explorer.scenes import lit_scene, uv_sphere
        scene, cam = lit_scene([uv_sphere(tessellation=kw["tessellation"])])
    else:
        scene, cam = build_scene(scene_name, **kw)
    monkeypatch.setattr(R, "HZ_MIN_BACK_AREA", 0)         # small test scenes: use it anyway
    on = render(scene, cam, "phong", size, conventions=conventions, cache=False)
    monkeypatch.setattr(R, "HIERARCHICAL_Z", False)
    off = render(scene, cam, "phong", size, conventions=conventions, cache=False)
    assert on.stage("rasterize").counts["hidden_z_rejected"] > share * len(on.triangles["culled"])
    assert off.stage("rasterize").counts["hidden_z_rejected"] == 0
    for name, a in _buffers(on).items():
        np.testing.assert_array_equal(a, _buffers(off)[name], err_msg=name)
    assert on.coverage.max() >= 2
    # The pixel story still lists the rejected back face under a front one.
    y, x = np.argwhere((on.coverage == 2) & (on.face >= 0))[0]
    frags = on.explain(x, y).to_dict()["fragments"]
    assert len(frags) == 2


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_fast_interpolation_equals_the_readable_one(precision):
    """The component-major per-pixel interpolation (the default) against the readable per-pixel
    path (used when perspective_barycentrics is substituted), clipped faces included."""
    from pipeline.fast.interpolate import interpolate
    from pipeline.interpolate import run_interpolate
    floor = Mesh([[-30, -1.2, 20], [30, -1.2, 20], [0, -1.2, -60]], [[0, 1, 2]],
                 normals=[[0, 1, 0], [0.3, 0.95, 0], [0, 0.95, 0.3]])    # crosses the near plane
    sphere, cam = build_scene("sphere", tessellation=40)
    scene = Scene([floor, sphere.meshes[0]], [DirectionalLight()])
    f = render(scene, cam, "phong", (150, 110), precision=precision, cache=False)
    vis = f.triangles["visible"]
    assert f.triangles["clipped"][vis].any() and (~f.triangles["clipped"][vis]).sum() > 500
    dtype = np.float32 if precision == "float32" else np.float64
    fast = interpolate(f.depth_out, f.vertex_out, f.projected, f.size, dtype)
    slow = run_interpolate(f.depth_out, f.vertex_out, f.projected, f.size)
    np.testing.assert_array_equal(fast.pix, slow.pix)
    np.testing.assert_array_equal(fast.face, slow.face)
    np.testing.assert_array_equal(fast.front, slow.front)
    tol = 2e-4 if precision == "float32" else 1e-11
    assert fast.position.dtype == dtype
    np.testing.assert_allclose(fast.position, slow.position, atol=tol * 10)
    np.testing.assert_allclose(fast.normal, slow.normal, atol=tol)
    np.testing.assert_array_equal(fast.bary, slow.bary)        # computed lazily, same code
    np.testing.assert_array_equal(fast.depth, slow.depth)


def test_outcodes_equal_the_plane_form():
    """The clip stage's comparisons (x < -w, ...) against plane · (x, y, z, w) < 0, on random
    points and on points exactly on every plane."""
    from pipeline.clip import CLIP_PLANES, FRUSTUM_PLANES, GUARD, outcodes
    rng = np.random.default_rng(3)
    P = rng.normal(size=(4000, 4)) * rng.choice([1e-3, 1, 1e3], size=(4000, 1))
    # Points exactly on a plane: x, y or z set to +-w or +-GUARD w.
    on = P[:1200].copy()
    i = np.arange(1200)
    sign = np.where(i % 2, 1.0, -1.0)
    scale = np.where(i % 4 < 2, 1.0, GUARD)
    on[i, i % 3] = on[:, 3] * sign * scale
    P = np.concatenate([P, on])
    # ... and sets of points all inside the frustum, some exactly on its planes (the stage's
    # shortcut for them), one with a single point just outside.
    w = rng.uniform(1e-3, 1e3, size=(3000, 1))
    inside = np.hstack([rng.uniform(-1, 1, size=(3000, 3)) * w, w])
    inside[:300, 0], inside[300:600, 1], inside[600:900, 2] = (
        inside[:300, 3], -inside[300:600, 3], inside[600:900, 3])
    outside = inside.copy()
    outside[7, 1] = np.nextafter(outside[7, 3], np.inf)
    for points in (P, inside, outside):
        for planes, code in zip((FRUSTUM_PLANES, CLIP_PLANES), outcodes(points)):
            expect = ((points @ planes.T < 0) * (1 << np.arange(6))).sum(axis=1)
            np.testing.assert_array_equal(code, expect)
    assert not outcodes(inside)[0].any() and outcodes(outside)[0][7] == 8


@pytest.mark.parametrize("z_test, later_wins", [(True, False), (True, True), (False, False)])
def test_packed_zbuffer_equals_the_readable_z_test(z_test, later_wins):
    """``fast.zbuffer.DepthBuffer`` (packed keys, ``ufunc.at``, fragments in any order) against
    ``depth.resolve_in_order`` (draw order, the depth test as a function) and the minimal
    pipeline's last-drawn-wins: the same winner at every pixel, equal depths (ties: GL_LESS
    keeps the first drawn, GL_LEQUAL the last) and empty pixels included."""
    from pipeline.depth import depth_test_lequal, depth_test_less, resolve_in_order
    from pipeline.fast.zbuffer import DepthBuffer
    rng = np.random.default_rng(7)
    n_pix, key_bits = 400, 12
    pix = rng.integers(0, n_pix - 50, 3000)         # the last 50 pixels stay empty
    z = rng.integers(0, 40, 3000) / 40.0            # few distinct depths: many ties
    key = rng.permutation(3000).astype(np.int64)    # draw keys (distinct)
    buf = DepthBuffer(n_pix, key_bits, z_test, later_wins)
    for part in np.array_split(rng.permutation(3000), 7):      # pieces in any order
        buf.add_packed(pix[part], buf.pack(z[part], key[part]))
    if z_test:
        want, coverage, _ = resolve_in_order(pix, z, key, n_pix, depth_test_lequal if later_wins
                                             else depth_test_less)
    else:
        want = np.full(n_pix, -1, np.int64)
        np.maximum.at(want, pix, key)
        coverage = np.bincount(pix, minlength=n_pix)
    np.testing.assert_array_equal(buf.winners(), want)
    np.testing.assert_array_equal(buf.coverage, coverage)
    assert (want[-50:] == -1).all() and (want[:-50] >= 0).sum() > 300
