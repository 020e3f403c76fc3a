"""``render(..., processes=2)``: the faces and the visible pixels split with a worker process
(pipeline.parallel) give exactly the serial frame — every buffer, flag and term — and a failing
worker never reaches the frame."""
import os
import signal
import warnings

import numpy as np
import pytest

from explorer.scenes import build_scene, lit_scene, torus, translation, uv_sphere
from pipeline import Camera, DirectionalLight, PointLight, render
from pipeline import parallel

BUFFERS = ("color", "depth", "face", "mesh", "coverage", "normal", "position", "front", "bary")


@pytest.fixture(autouse=True)
def own_worker():
    """This thread keeps the worker while a test runs: other threads of the test process (the
    browser tests' in-process app server renders with processes=2) then render alone instead
    of using — or meeting the patched methods of — the worker a test is checking."""
    with parallel._LOCK:
        yield


def assert_same_frame(a, b):
    """Every buffer of the contract, the per-face flags, each term per light, the 8-bit image
    and one pixel's story are identical."""
    for name in BUFFERS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and np.array_equal(x, y), name
    for k, flags in a.triangles.items():
        assert np.array_equal(flags, b.triangles[k]), k
    assert sorted(a.terms) == sorted(b.terms)
    for k in a.terms:
        assert np.array_equal(a.terms[k], b.terms[k]), k
    assert np.array_equal(a.rgb8(), b.rgb8())
    ys, xs = np.nonzero(a.face >= 0)
    if len(ys):
        y, x = ys[len(ys) // 2], xs[len(xs) // 2]
        assert str(a.explain(x, y)) == str(b.explain(x, y))


def assert_another_thread_gets_the_worker():
    """No level of the worker's lock is left held by this thread's frames: another thread
    acquires it."""
    import threading
    got = []

    def other_thread():
        got.append(parallel._LOCK.acquire(timeout=2))
        if got[-1]:
            parallel._LOCK.release()

    parallel._LOCK.release()        # (the fixture's hold: no other level may be left)
    try:
        t = threading.Thread(target=other_thread)
        t.start()
        t.join()
    finally:
        parallel._LOCK.acquire()
    assert got == [True]


def both(scene, cam, mode, size, **kw):
    serial = render(scene, cam, mode, size, cache=False, **kw)
    split = render(scene, cam, mode, size, cache=False, processes=2, **kw)
    return serial, split


def notes(frame, stage):
    return " ".join(n for r in frame.stages if r.name == stage for n in r.notes)


@pytest.fixture(scope="module")
def big_sphere():
    """25,088 faces: above MIN_FACES, so the real threshold is exercised."""
    return build_scene("sphere", tessellation=56, lights=[PointLight((2, 2.5, 4))])


@pytest.mark.parametrize("conventions, precision", [("vtk", "float32"), ("textbook", "float64")])
def test_split_frame_equals_serial(big_sphere, conventions, precision):
    scene, cam = big_sphere
    assert len(scene.meshes[0].faces) >= parallel.MIN_FACES
    a, b = both(scene, cam, "phong", (160, 128), conventions=conventions, precision=precision)
    assert_same_frame(a, b)
    assert "faces split between 2 processes: the worker drew" in notes(b, "rasterize")
    assert "split between 2 processes" in notes(b, "interpolate")
    assert "2 processes" not in notes(a, "rasterize")
    # The counts that do not depend on how the faces were batched are the serial frame's.
    # (Not "fragments" or "hidden_z_rejected": each share's hierarchical z rejects against
    # its own depth buffer.)
    ra, rb = ({r.name: r.counts for r in f.stages} for f in (a, b))
    for k in ("culled", "degenerate", "no_pixel_centre"):
        assert ra["rasterize"][k] == rb["rasterize"][k], k
    assert ra["depth"] == rb["depth"]


@pytest.mark.parametrize("mode, cull", [("minimal", False), ("zbuffer", True), ("flat", False),
                                        ("gouraud", False), ("phong", True)])
def test_every_mode_and_culling(monkeypatch, mode, cull):
    """Small scenes (the threshold lowered): the minimal pipeline's last-drawn-wins merge
    (largest draw key), culling, and two meshes overlapping across the two shares."""
    monkeypatch.setattr(parallel, "MIN_FACES", 0)
    a_mesh, b_mesh = torus(tessellation=40), uv_sphere(0.6, tessellation=24)
    b_mesh.transform = translation((0.3, 0.1, 0.2))
    scene, cam = lit_scene([a_mesh, b_mesh], lights=[
        PointLight((2, 2.5, 4)), DirectionalLight((1, -1, -1), color=(0.5, 0.6, 1.0))])
    a, b = both(scene, cam, mode, (96, 80), cull_backfaces=cull, unlit="face")
    assert_same_frame(a, b)
    assert "2 processes" in notes(b, "rasterize")


@pytest.mark.parametrize("mode", ["flat", "gouraud", "phong"])
def test_every_lit_mode_in_vtk_conventions(big_sphere, mode):
    """VTK's flat lights every pixel with its face normal: the worker, which holds the
    interpolated normals of its pixels, must not light them (it did, once: the split frame's
    flat colours were off by up to 0.017)."""
    scene, cam = big_sphere
    a, b = both(scene, cam, mode, (160, 128), conventions="vtk", precision="float32")
    assert_same_frame(a, b)
    assert "2 processes" in notes(b, "rasterize")


def test_the_worker_follows_moved_vertices(big_sphere):
    """The worker keeps the world positions and normals it was sent while they are the same
    arrays (a mesh's arrays are read-only: new values are new arrays); moved vertices, or a
    model transform (new world positions every frame), reach it."""
    import copy
    scene, cam = big_sphere
    scene = copy.deepcopy(scene)
    mesh = scene.meshes[0]
    sent = []
    send = parallel.Worker.send

    def counting(self, msg, vert=None, **kw):
        send(self, msg, vert, **kw)
        sent.append("vertices" in msg)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(parallel.Worker, "send", counting)
        for step in range(4):
            if step == 2:
                mesh.vertices = mesh.vertices * 0.8
            if step == 3:
                mesh.transform = translation((0.1, -0.2, 0.0))
            sent.clear()
            split = render(scene, cam, "phong", (160, 128), cache=False, processes=2)
            assert_same_frame(render(scene, cam, "phong", (160, 128), cache=False), split)
            assert sent[0] == (step != 1), step      # sent with the draw request, or held


def test_the_worker_projects_a_single_static_mesh_itself(monkeypatch, big_sphere):
    """One mesh without a model transform: its faces go to the worker before this process's
    vertex stage, and the worker projects the vertices itself — the same frame."""
    scene, cam = big_sphere
    early = []
    start = parallel.start_draw
    monkeypatch.setattr(parallel, "start_draw", lambda *a: (early.append(start(*a)),
                                                            early[-1])[1])
    a, b = both(scene, cam, "phong", (160, 128), conventions="vtk", precision="float32")
    assert len(early) == 1 and early[0] is not None
    assert_same_frame(a, b)


def test_an_early_request_the_worker_read_otherwise_is_drawn_here(monkeypatch, big_sphere):
    """The worker reports which faces it drew; if that is not this process's other share (it
    projected the vertices itself), the share is drawn here — a warning, the same frame."""
    scene, cam = big_sphere
    start = parallel.start_draw

    def skewed(*a):
        early = start(*a)
        early = early._replace(share=early.share + 0.1)     # this process expects another h
        early.w.early = early
        return early

    monkeypatch.setattr(parallel, "start_draw", skewed)
    serial = render(scene, cam, "phong", (160, 128), cache=False)
    with pytest.warns(RuntimeWarning, match="the worker drew faces"):
        split = render(scene, cam, "phong", (160, 128), cache=False, processes=2)
    assert_same_frame(serial, split)


def test_a_draw_the_worker_fails_drops_the_interpolation_sent_after_it(monkeypatch,
                                                                       big_sphere):
    """The interpolation request goes out before the worker's draw is answered. When that
    draw raises in the worker, its depth buffer is not of this frame: the queued request
    fails there and its answer is dropped; this process draws and interpolates that share
    (a warning, the same frame), and the worker serves the next frame."""
    scene, cam = big_sphere
    serial = render(scene, cam, "phong", (160, 128), cache=False)
    send = parallel.Worker.send
    ops = []

    def bad_draw(self, msg, vert=None, **kw):
        ops.append(msg["op"])
        if msg["op"] == "draw":
            msg = dict(msg, tie_rule="no such rule")      # raises in the worker's draw
        send(self, msg, vert, **kw)

    monkeypatch.setattr(parallel.Worker, "send", bad_draw)
    with pytest.warns(RuntimeWarning, match="(?s)no such rule.*drawn in this process") as got:
        split = render(scene, cam, "phong", (160, 128), cache=False, processes=2)
    assert len(got) == 1                # (the dropped answer's own error is not reported)
    assert ops[:2] == ["draw", "interpolate_merged"]
    assert "split between 2 processes" in notes(split, "interpolate")   # (asked again)
    assert_same_frame(serial, split)
    monkeypatch.setattr(parallel.Worker, "send", send)
    w = parallel.worker()
    assert w.alive()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        again = render(scene, cam, "phong", (160, 128), cache=False, processes=2)
    assert parallel.worker() is w
    assert "split between 2 processes" in notes(again, "interpolate")
    assert_same_frame(serial, again)


def test_joined_results_in_shared_memory_outlive_later_frames(monkeypatch, big_sphere):
    """Both processes write their pixels' light factors, terms and colours into one block of
    this process's shared memory (``parallel._Pool``): a frame that is kept keeps its block —
    later frames, lit otherwise, never write into it — and the blocks of dropped frames are
    reused (no reference cycles keep a frame alive)."""
    import gc
    # (room for the blocks the stage caches of earlier tests' frames still hold)
    monkeypatch.setattr(parallel._Pool, "IN_USE", 1 << 40)
    scene, cam = big_sphere
    kw = dict(cache=False, processes=2, conventions="vtk", precision="float32")
    render(scene, cam, "phong", (160, 128), **kw)   # (the pool's blocks sized by this frame)
    kept = render(scene, cam, "phong", (160, 128), **kw)
    want = {"rgb8": kept.rgb8().copy(), "color": kept.color.copy(),
            "diffuse": kept._pixel_terms["diffuse"][0].scale.copy()}
    assert "split between 2 processes" in notes(kept, "interpolate")
    other, _ = lit_scene(list(scene.meshes), [PointLight((-3.0, 1.0, 2.0))])
    made = []
    for _ in range(8):
        f = render(other, cam, "phong", (160, 128), **kw)
        assert not np.array_equal(f.rgb8(), want["rgb8"])
        made.append(len(parallel._POOL.made))
    del f
    # (the dropped frames' blocks reused: the pool stops growing — a frame holds two blocks,
    # its G-buffer's and its lighting's, and the last one is alive while the next renders)
    assert made[-1] == made[3], made
    gc.collect()
    assert np.array_equal(kept.rgb8(), want["rgb8"])
    assert np.array_equal(kept.color, want["color"])
    assert np.array_equal(kept._pixel_terms["diffuse"][0].scale, want["diffuse"])
    assert_same_frame(render(scene, cam, "phong", (160, 128), cache=False, conventions="vtk",
                             precision="float32"), kept)
    # The G-buffer's arrays are the pool's too: the worker interpolated its columns into them.
    base = kept._g.position
    while isinstance(base, np.ndarray):
        base = base.base
    assert any(base is block._mmap for block in parallel._POOL.made)


def test_a_full_pool_joins_the_results_here(monkeypatch, big_sphere):
    """When the pool's blocks in use reach their budget (stage caches keep frames), the
    results are joined in this process's memory, the worker's rows copied out of its block:
    the same frame, no warning."""
    monkeypatch.setattr(parallel._Pool, "IN_USE", 0)
    scene, cam = big_sphere
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        serial, split = both(scene, cam, "phong", (160, 128), conventions="vtk")
    assert "each process at its pixels" in notes(split, "shade")
    assert_same_frame(serial, split)


@pytest.mark.parametrize("stage", ["run_vertex", "_lighting"])
def test_a_frame_that_fails_with_a_request_out_leaves_the_worker_usable(monkeypatch,
                                                                        big_sphere, stage):
    """A stage raises while a request is out: the vertex stage after the faces went to the
    worker, the lighting stage before taking the answer of the request in which the worker
    interpolated and lit its pixels. The error reaches the caller, the answer is taken (or
    dropped) and the lock released — another thread can use the worker, and the next frame
    is the serial one, split again, without a warning."""
    scene, cam = big_sphere
    R = __import__("pipeline.render", fromlist=[stage])
    original = getattr(R, stage)

    def broken(*a, **k):
        raise RuntimeError(f"{stage} broke")

    monkeypatch.setattr(R, stage, broken)
    with pytest.raises(RuntimeError, match=f"{stage} broke"):
        render(scene, cam, "phong", (160, 128), cache=False, processes=2)
    monkeypatch.setattr(R, stage, original)
    assert parallel._WORKER is not None and parallel._WORKER.early is None
    assert not parallel._WORKER.pending
    assert_another_thread_gets_the_worker()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        serial, split = both(scene, cam, "phong", (160, 128))
    assert "each process at its pixels" in notes(split, "shade")
    assert_same_frame(serial, split)


@pytest.mark.parametrize("size", [(64, 48), (3, 2), (2, 1), (1, 1)])
@pytest.mark.parametrize("view", ["away", "into"])
def test_no_one_or_a_few_visible_pixels(big_sphere, view, size):
    """The splits at their edges: nothing visible (the camera looks away), or the image is
    all sphere with one, two or six pixels — one process's share then empty or one pixel."""
    scene, _ = big_sphere
    cam = (Camera(eye=(0, 0, 4), target=(0, 0, 8), up=(0, 1, 0), fov=30, near=0.1, far=100)
           if view == "away" else
           Camera(eye=(0, 0, 400), target=(0, 0, 0), up=(0, 1, 0), fov=0.1, near=0.1,
                  far=1000))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        serial, split = both(scene, cam, "phong", size, conventions="vtk")
    assert (split.face >= 0).all() if view == "into" else (split.face < 0).all()
    assert_same_frame(serial, split)


def test_the_terms_computed_with_the_light_factors_follow_the_material(big_sphere):
    """One mesh, phong: both processes shade their pixels with the light factors, and the
    shade stage joins them — while the material is the one they used. A material change
    re-runs shade on the cached lighting (here); changing it back, once the shade stage's
    cache has forgotten it, takes the joined terms again. Every frame is the one-process
    frame."""
    import copy
    from dataclasses import replace
    scene, cam = big_sphere
    scenes = [copy.deepcopy(scene) for _ in range(2)]
    base = scene.meshes[0].material
    others = (replace(base, ks=0.9, n=12.0), replace(base, kd=0.3))
    for k, material in enumerate((base, *others, base)):
        frames = []
        for s, p in zip(scenes, (1, 2)):
            s.meshes[0].material = material
            frames.append(render(s, cam, "phong", (160, 128), conventions="vtk",
                                 precision="float32", processes=p))
        assert_same_frame(*frames)
        joined = "computed with the light factors" in notes(frames[1], "shade")
        assert joined == (k in (0, 3)), k
        if k == 3:
            assert frames[1].stage("shade").skipped is None       # joined again, not cached
        assert (frames[1]._pixel_words is not None) == joined
        if k:
            assert "cached" in str(frames[1].stages[6].skipped)     # lighting reused


def test_gouraud_after_phong_with_two_processes(big_sphere):
    """Phong's split G-buffer keeps no barycentric weights (the worker sends none); Gouraud,
    reusing it from the cache, computes them here: the one-process Gouraud frame."""
    import copy
    scene, cam = big_sphere
    scene = copy.deepcopy(scene)
    phong = render(scene, cam, "phong", (160, 128), processes=2)
    assert "split between 2 processes" in notes(phong, "interpolate")
    assert phong._g._weights is None
    cached = render(scene, cam, "gouraud", (160, 128), processes=2)
    assert "cached" in str(cached.stages[5].skipped)
    assert_same_frame(render(scene, cam, "gouraud", (160, 128), cache=False), cached)


def test_clipped_and_offscreen_faces(monkeypatch):
    """A camera inside the sphere's near-plane reach: some faces are clipped into
    sub-triangles (drawn by this process's share), many are off-screen (the shares split
    ``clip.simple``, not the face ids)."""
    monkeypatch.setattr(parallel, "MIN_FACES", 0)
    scene, _ = build_scene("sphere", tessellation=40, lights=[PointLight((0.5, 0.5, 2))])
    cam = Camera.look_at((0.0, 0.3, 1.02), (0.0, -0.5, 0.0), fov=70, near=0.1, far=10)
    a, b = both(scene, cam, "phong", (120, 90), conventions="vtk")
    flags = a.triangles
    assert flags["clipped"].any() and flags["offscreen"].any()
    assert_same_frame(a, b)


def test_a_failing_worker_never_reaches_the_frame(monkeypatch, big_sphere):
    """The worker's answer fails (as if it had raised or died): its share of the faces and of
    the pixels is done in this process, with a warning naming the cause — same frame."""
    scene, cam = big_sphere
    serial = render(scene, cam, "phong", (128, 128), cache=False)

    answer = parallel.Worker.answer

    def broken(self):
        answer(self)              # (consumed, as a real error answer is)
        raise parallel.WorkerError("the worker raised ValueError: injected")

    monkeypatch.setattr(parallel.Worker, "answer", broken)
    with pytest.warns(RuntimeWarning, match="injected; .* in this process instead"):
        split = render(scene, cam, "phong", (128, 128), cache=False, processes=2)
    assert_same_frame(serial, split)


def test_a_dead_worker_is_replaced(big_sphere):
    scene, cam = big_sphere
    first = render(scene, cam, "phong", (128, 128), cache=False, processes=2)
    w = parallel.worker()
    w.process.kill()
    w.process.join(timeout=5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")        # a dead idle worker is replaced silently
        again = render(scene, cam, "phong", (128, 128), cache=False, processes=2)
    assert parallel.worker() is not w and parallel.worker().alive()
    assert_same_frame(first, again)


@pytest.mark.parametrize("op", ["draw", "interpolate_merged", "light"])
def test_a_worker_dying_mid_frame(monkeypatch, big_sphere, op):
    """Killed right after it received a request — to draw its faces, to interpolate (and
    light) its pixels (sent as soon as this process has drawn), to light them again (a
    cached frame whose light moved): this process finds it dead and does that share itself.
    Same frame, a warning."""
    scene, cam = big_sphere
    if op == "light":       # (a frame from scratch lights in the interpolation's request)
        scene, cam = build_scene("sphere", tessellation=56, lights=[PointLight((2, 2.5, 4))])
        render(scene, cam, "phong", (128, 128), conventions="vtk", processes=2)
        scene.lights = [PointLight((-2, 1, 3))]
        serial = render(scene, cam, "phong", (128, 128), cache=False, conventions="vtk")
        kw = {}
    else:
        serial = render(scene, cam, "phong", (128, 128), cache=False, conventions="vtk")
        kw = {"cache": False}
    send = parallel.Worker.send

    def send_then_die(self, msg, vert=None, **kw):
        if msg["op"] == op:        # stopped first: it cannot answer before it dies
            os.kill(self.process.pid, signal.SIGSTOP)
        send(self, msg, vert, **kw)
        if msg["op"] == op:
            self.process.kill()
            self.process.join(timeout=5)

    monkeypatch.setattr(parallel.Worker, "send", send_then_die)
    with pytest.warns(RuntimeWarning, match="died"):
        split = render(scene, cam, "phong", (128, 128), conventions="vtk", processes=2, **kw)
    assert_same_frame(serial, split)


def test_small_scenes_and_readable_stages_stay_in_one_process(big_sphere):
    scene, cam = build_scene("sphere", tessellation=12)
    assert len(scene.meshes[0].faces) < parallel.MIN_FACES
    f = render(scene, cam, "phong", (64, 64), processes=2)
    assert "2 processes" not in notes(f, "rasterize")
    # A substituted raster stage must decide every fragment itself: no split.
    from pipeline.rasterize import edge_function
    scene, cam = big_sphere
    f = render(scene, cam, "zbuffer", (48, 48), processes=2,
               overrides={"edge_function": edge_function})
    assert "2 processes" not in notes(f, "rasterize")


@pytest.mark.parametrize("bad", [0, 3, True, 1.5, "2"])
def test_processes_is_validated(bad):
    scene, cam = build_scene("quad")
    with pytest.raises(ValueError, match="processes must be 1 or 2"):
        render(scene, cam, "phong", (16, 16), processes=bad)


def test_balance_moves_towards_equal_finish():
    b = parallel._Balance()
    b.update(mine_ms=10.0, mine_n=100, theirs_ms=20.0, theirs_n=100)   # the worker is slower
    assert b.share == pytest.approx(2 / 3)              # (the first measurement: all the way)
    b.update(20.0, 200, 20.0, 100)                      # equal finish: it stays
    assert b.share == pytest.approx(2 / 3)
    b.update(10.0, 100, 10.0, 100)                      # then half-way towards 1/2
    assert b.share == pytest.approx((2 / 3 + 1 / 2) / 2)
    for _ in range(20):
        b.update(10.0, 100, 20.0, 100)
    assert b.share == pytest.approx(2 / 3, abs=1e-3)     # 2/3 * 10 == 1/3 * 20
    b.update(0.0, 100, 5.0, 100)                          # no measurement: unchanged
    assert b.share == pytest.approx(2 / 3, abs=1e-3)
    # The worker's answer takes 2 ms to arrive: this process takes more, to finish as it does
    # (110 items x 0.1 ms = 90 x 0.1 + 2).
    b = parallel._Balance()
    for _ in range(30):
        b.update(10.0, 100, 10.0, 100, lag_ms=2.0)
    assert b.lag == pytest.approx(2.0) and b.share == pytest.approx(0.55, abs=1e-3)


def test_each_kind_of_frame_keeps_its_balance():
    """Frames of another kind (culling on, another size) learn their own shares; the 16 most
    recent kinds are kept."""
    table = {}
    a = parallel._balance(table, "a")
    a.update(10.0, 1, 30.0, 1)      # this process 3x as fast: it should take more
    assert a.share > parallel.MAIN_SHARE
    assert parallel._balance(table, "b").share == parallel.MAIN_SHARE
    assert parallel._balance(table, "a") is a
    for k in range(20):
        parallel._balance(table, k)
    assert len(table) == 16 and "a" not in table and 19 in table


@pytest.mark.parametrize("order", [1, -1])
def test_two_sided_lighting_and_material_updates(monkeypatch, order):
    """The worker lights its own pixels from the normals it interpolated, flipping those of
    back-facing pixels (two-sided lighting: half the faces wound the other way, of both
    processes' shares of the faces); a later
    material-only change reuses the cached lighting — both as in one process."""
    monkeypatch.setattr(parallel, "MIN_FACES", 0)
    sent = []
    send = parallel.Worker.send
    monkeypatch.setattr(parallel.Worker, "send",
                        lambda self, msg, vert=None, **kw: (sent.append(msg["op"]),
                                                            send(self, msg, vert, **kw))[1])
    mesh = uv_sphere(tessellation=32)
    faces = mesh.faces.copy()
    faces[::2] = faces[::2, ::-1]
    # Top rings first, then bottom rings first: the faces under the worker's pixels (the last
    # rows) are in its own share of the faces, then in this process's, whose back faces it
    # sends along.
    faces = np.ascontiguousarray(faces[::order])
    from pipeline import Mesh
    scenes = [lit_scene([Mesh(mesh.vertices, faces, normals=mesh.vertex_normals)],
                        lights=[PointLight((2, 2.5, 4)), DirectionalLight((0, 0, -1))])
              for _ in range(2)]
    frames = [render(s, c, "phong", (96, 96), conventions="vtk", processes=p)
              for (s, c), p in zip(scenes, (1, 2))]
    assert not frames[0].front.all() and frames[0].front[frames[0].face >= 0].any()
    assert_same_frame(*frames)
    # (lit in the interpolation's request: this process sent the back faces of its share)
    assert sent == ["draw", "interpolate_merged"]
    assert "each process at its pixels" in notes(frames[1], "shade")
    for s, _ in scenes:
        s.meshes[0].material = s.meshes[0].material.__class__(ka=0.2, kd=0.5, ks=0.8, n=8.0)
    updated = [render(s, c, "phong", (96, 96), conventions="vtk", processes=p)
               for (s, c), p in zip(scenes, (1, 2))]
    assert "cached" in str(updated[1].stages[-3].skipped)       # lighting reused
    assert_same_frame(*updated)


def test_a_busy_worker_means_this_process(big_sphere):
    """Another thread's frame holds the worker: this frame is drawn here, not interleaved
    with that frame's requests."""
    import threading
    scene, cam = big_sphere
    serial = render(scene, cam, "phong", (128, 128), cache=False)
    held, done = threading.Event(), threading.Event()

    def other_frame():            # another thread's frame holds the worker
        with parallel._LOCK:
            held.set()
            done.wait(60)

    parallel._LOCK.release()      # (the fixture's hold: let the other thread take it)
    t = threading.Thread(target=other_frame)
    t.start()
    try:
        assert held.wait(10)
        busy = render(scene, cam, "phong", (128, 128), cache=False, processes=2)
    finally:
        done.set()
        t.join(10)
        parallel._LOCK.acquire()
    assert "2 processes" not in notes(busy, "rasterize") + notes(busy, "interpolate")
    assert_same_frame(serial, busy)


def test_a_script_without_main_guard_runs_once(tmp_path):
    """The worker is spawned (a fresh interpreter): it must not re-run the user's script,
    which has no ``if __name__ == "__main__"`` guard."""
    import subprocess
    import sys
    script = tmp_path / "user_script.py"
    script.write_text(
        "from explorer.scenes import build_scene\n"
        "from pipeline import render\n"
        "print('script body ran')\n"
        "scene, cam = build_scene('sphere', tessellation=60)\n"
        "f = render(scene, cam, 'phong', (64, 64), processes=2)\n"
        "print('split', '2 processes' in ' '.join(n for s in f.stages for n in s.notes))\n")
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                         timeout=120, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.count("script body ran") == 1
    assert "split True" in out.stdout
    assert "leaked" not in out.stderr and "Traceback" not in out.stderr


def _native_thread_cpu() -> dict:
    """{thread id: CPU seconds} of this process's threads that Python did not start (OpenBLAS's
    pool is such; the app server's threads of the browser tests are Python's)."""
    import threading
    python = {t.native_id for t in threading.enumerate()}
    tick = os.sysconf("SC_CLK_TCK")
    out = {}
    for tid in os.listdir("/proc/self/task"):
        if int(tid) in python:
            continue
        try:
            fields = open(f"/proc/self/task/{tid}/stat").read().rsplit(")", 1)[1].split()
        except OSError:                  # the thread ended meanwhile
            continue
        out[tid] = (int(fields[11]) + int(fields[12])) / tick      # utime + stime
    return out


@pytest.mark.skipif(not os.path.isdir("/proc/self/task"), reason="needs Linux's /proc")
def test_a_frame_keeps_to_one_core():
    """A frame runs on the calling thread alone: no BLAS helper threads busy-waiting on the
    core the worker needs (NumPy's matmul handed the 100k-vertex transform to OpenBLAS, whose
    threads spun after each call: a two-process frame took 80 instead of 54 ms)."""
    import time
    scene, cam = build_scene("sphere", tessellation=230)        # 105k vertices
    assert len(scene.meshes[0].vertices) > 100_000
    render(scene, cam, "phong", (48, 48), cache=False)
    before, t0 = _native_thread_cpu(), time.perf_counter()
    for _ in range(4):
        render(scene, cam, "phong", (48, 48), cache=False)
        time.sleep(0.02)     # a spinning helper thread keeps spinning here too
    wall = time.perf_counter() - t0
    after = _native_thread_cpu()
    helpers = sum(after[t] - before.get(t, 0.0) for t in after)
    assert helpers < 0.1 * wall + 0.02, (helpers, wall)


def test_an_unclaimed_prefetch_never_reaches_another_frame(big_sphere):
    """The worker starts interpolating as soon as the depth buffers are merged. If nobody
    claims that answer, the next request takes and drops it first."""
    scene, cam = big_sphere
    # An unclaimed prefetch (the interpolation never asked for it), then another scene.
    f = render(scene, cam, "phong", (128, 128), cache=False, processes=2)
    raster = parallel.rasterize(f._vert, f._clip, f._proj, f.size, "top-left", True, False,
                                False, prefetch=np.float64)
    assert raster.prefetch is not None and parallel.worker().prefetch is not None
    other, cam2 = build_scene("torus", tessellation=60)
    a = render(other, cam2, "phong", (96, 96), cache=False)
    b = render(other, cam2, "phong", (96, 96), cache=False, processes=2)
    assert_same_frame(a, b)
    assert "split between 2 processes" in notes(b, "interpolate")


def test_moving_a_light_relights_a_cached_frame(big_sphere):
    """A light-only change re-runs lighting on the cached G-buffer: the worker lights the
    pixels it still holds, and after other frames replaced them this process does — without
    a warning either way, and as in one process."""
    import copy
    scene, cam = big_sphere
    scenes = [copy.deepcopy(scene) for _ in range(2)]
    for s, p in zip(scenes, (1, 2)):
        render(s, cam, "phong", (128, 128), processes=p)
    other, cam2 = build_scene("torus", tessellation=60)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for k in range(3):
            for s in scenes:
                s.lights[0] = PointLight((-2 + k, 2.5, 4))
            frames = [render(s, cam, "phong", (128, 128), processes=p)
                      for s, p in zip(scenes, (1, 2))]
            assert "cached" in str(frames[1].stages[5].skipped)     # interpolate reused
            assert_same_frame(*frames)
            if k == 0:      # other frames replace the pixels the worker holds
                render(other, cam2, "phong", (96, 96), processes=2)
            else:           # ... or an interpolation nobody claims does
                f = render(other, cam2, "phong", (96, 96), cache=False, processes=2)
                parallel.rasterize(f._vert, f._clip, f._proj, f.size, "top-left", True, False,
                                   False, prefetch=np.float64)


def test_a_worker_that_cannot_start(monkeypatch, big_sphere):
    """No worker process can be started: the frame is drawn in this process, with a warning
    that says why."""
    scene, cam = big_sphere
    serial = render(scene, cam, "phong", (96, 96), cache=False)
    parallel.stop()

    def refuse(self):
        raise RuntimeError("no processes here")

    monkeypatch.setattr(parallel.Worker, "__init__", refuse)
    with pytest.warns(RuntimeWarning, match="could not start the worker process: "
                                            "RuntimeError: no processes here"):
        split = render(scene, cam, "phong", (96, 96), cache=False, processes=2)
    assert_same_frame(serial, split)
    assert "2 processes" not in notes(split, "rasterize")
