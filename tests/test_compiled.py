"""The compiled backend (``pipeline/fast/compiled``, numba) against the NumPy fast path.

Both backends must give every buffer bit for bit — colour, 8-bit image, depth, face and mesh
ids, coverage, barycentrics, normals, positions, facing, every term, the per-vertex and per-face
arrays, the stage records' counts of what the frame holds — in every mode and option: random
scenes (hypothesis, the stress suite's strategies), the catalog under its cameras (near-plane
cuts, orthographic), tiny triangles, substituted stages and shaders. Then what happens without
numba, or when compiling fails (subprocesses: it turns the kernels off for the whole process).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from explorer.reference.agreement import camera_variant
from explorer.scenes import SCENES, build_scene
from pipeline import (Camera, DirectionalLight, Material, Mesh, PointLight, Scene,
                      lecture_model, render)
from pipeline import depth as core_depth
from pipeline import rasterize as core_rasterize
from pipeline import shade as core_shade
from pipeline.fast import compiled
from test_stress import cameras, scenes

pytestmark = pytest.mark.skipif(compiled.load() is None,
                                reason=f"the compiled backend cannot run: {compiled.reason()}")

MODES = ("minimal", "zbuffer", "flat", "gouraud", "phong")
#: Counts that describe the work a backend did, not the frame: the compiled loop rasterizes
#: every kept triangle (no hierarchical z) in one call per triangle set.
WORK_COUNTS = {"rasterized", "fragments", "chunks", "hidden_z_rejected"}
ROOT = Path(__file__).resolve().parent.parent


def buffers(f) -> dict:
    """Every array a Frame holds, and its stage records' names, counts and skip reasons."""
    out = {"color": f.color, "rgb8": np.ascontiguousarray(f.rgb8())}
    for k in ("depth", "face", "mesh", "coverage", "bary", "normal", "position", "front"):
        out[k] = getattr(f, k)
    out.update({f"terms[{k}]": np.asarray(v) for k, v in f.terms.items()})
    out.update({f"vertices[{k}]": v for k, v in f.vertices.items()})
    out.update({f"triangles[{k}]": v for k, v in f.triangles.items()})
    out["stages"] = [(r.name, r.skipped, sorted((k, str(v)) for k, v in r.counts.items()
                                                if k not in WORK_COUNTS), r.notes)
                     for r in f.stages if r.name != "rasterize"] + [
        sorted((k, v) for k, v in f.stage("rasterize").counts.items() if k not in WORK_COUNTS)]
    out["gbuffer"] = (f.gbuffer.pix, f.gbuffer.face, f.gbuffer.front, f.gbuffer.position,
                      f.gbuffer.normal)
    if f.gbuffer.weights is not None:
        out["weights"] = f.gbuffer.weights
    return out


def bits(a: np.ndarray) -> np.ndarray:
    """The array's bytes as unsigned integers: equal only if bit for bit (-0.0 is not 0.0)."""
    a = np.ascontiguousarray(a)
    return a.view(f"u{a.itemsize}") if a.dtype.kind == "f" else a


def assert_same(a, b, what=""):
    """Two frames' buffers are identical bit for bit (dtypes and shapes too)."""
    A, B = buffers(a), buffers(b)
    assert A.keys() == B.keys(), what
    for k in A:
        x, y = A[k], B[k]
        if isinstance(x, tuple):
            for i, (u, v) in enumerate(zip(x, y)):
                assert u.dtype == v.dtype and np.array_equal(bits(u), bits(v)), \
                    f"{what}: {k}[{i}] differs"
        elif isinstance(x, np.ndarray):
            assert x.shape == y.shape and x.dtype == y.dtype, f"{what}: {k} shape/dtype"
            assert np.array_equal(bits(x), bits(y)), f"{what}: {k} differs"
        else:
            assert x == y, f"{what}: {k} differs"


def both(scene, cam, mode, size, **opts):
    """(NumPy frame, compiled frame), each checked to say which backend ran."""
    a = render(scene, cam, mode, size, cache=False, backend="numpy", **opts)
    b = render(scene, cam, mode, size, cache=False, backend="compiled", **opts)
    fast_raster = not opts.get("overrides")
    assert a.stage("rasterize").backend == ("numpy" if fast_raster else "core")
    assert b.stage("rasterize").backend == ("compiled" if fast_raster else "core")
    assert b.stage("depth").backend == b.stage("rasterize").backend
    return a, b


def shader(s):
    """A user's shader: the lecture's model, plus something only the inputs can give."""
    return lecture_model(s) * 0.9 + 0.05 * np.abs(s.n)


# -- random scenes, every option -----------------------------------------------------------------
@settings(max_examples=60, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(scene=scenes(), cam=cameras(), mode=st.sampled_from(MODES),
       precision=st.sampled_from(["float32", "float64"]),
       conventions=st.sampled_from(["textbook", "vtk"]),
       tie_rule=st.sampled_from([None, "top-left", "bottom-left"]),
       specular=st.sampled_from([None, "blinn", "phong"]), cull=st.booleans(),
       two_sided=st.sampled_from([None, True, False]), unlit=st.sampled_from(["material", "face"]),
       extra=st.sampled_from(["none", "none", "none", "shader", "raster", "bary"]),
       size=st.sampled_from([(24, 18), (40, 30), (17, 33)]), threads=st.sampled_from([1, 2, 3]))
def test_random_scenes_are_the_same_with_each_backend(scene, cam, mode, precision, conventions,
                                                      tie_rule, specular, cull, two_sided,
                                                      unlit, extra, size, threads):
    opts = dict(precision=precision, conventions=conventions, tie_rule=tie_rule,
                specular=specular, cull_backfaces=cull, two_sided=two_sided, unlit=unlit,
                threads=threads)      # (the compiled kernels' threads; NumPy runs in one)
    if extra == "shader" and mode not in ("minimal", "zbuffer"):
        opts["shader"] = shader
    elif extra == "raster":
        opts["overrides"] = {"edge_function": core_rasterize.edge_function}
    elif extra == "bary":
        opts["overrides"] = {"perspective_barycentrics": core_rasterize.perspective_barycentrics}
    a, b = both(scene, cam, mode, size, **opts)
    assert_same(a, b, f"{mode} {opts}")


# -- the catalog ---------------------------------------------------------------------------------
CATALOG_OPTIONS = [dict(), dict(conventions="vtk", precision="float32"),
                   dict(cull_backfaces=True, tie_rule="bottom-left", specular="phong"),
                   dict(two_sided=True, precision="float32", unlit="face")]
#: Catalog scenes that the near-clip camera's near plane cuts (the others are thin).
SOLIDS = ("cube", "cube-60", "sphere", "icosphere", "torus", "overlap")


@pytest.mark.parametrize("name", SCENES)
def test_catalog_is_the_same_with_each_backend(name):
    """Every catalog scene in every mode under the agreement report's cameras (the default,
    oblique, orthographic, and the near plane cutting the object), with the options in turn."""
    scene, cam = build_scene(name, lights=[DirectionalLight((-0.4, -0.6, -0.7)),
                                           PointLight(position=(2, 3, 2), color=(1, .9, .8))])
    k = 0
    for view in ("default", "oblique", "ortho", "near-clip"):
        c = camera_variant(cam, view)
        for mode in MODES:
            opts = CATALOG_OPTIONS[k % len(CATALOG_OPTIONS)]
            k += 1
            a, b = both(scene, c, mode, (64, 48), **opts)
            assert_same(a, b, f"{name} {view} {mode} {opts}")
            if view == "near-clip" and mode == "phong" and name in SOLIDS:
                assert a.stage("clip").counts["clipped"] > 0, "the near plane cuts nothing"


def test_threads_draw_the_same_pixels_and_are_checked(monkeypatch):
    """Two and three threads (bands of rows, shares of the pixels) give the NumPy frame bit for
    bit; ``threads`` and $PIPELINE_THREADS are whole numbers in 1..64."""
    for name in ("sphere", "overlap", "cube-60"):
        scene, cam = build_scene(name)
        for mode, opts in (("phong", {}), ("gouraud", dict(precision="float32",
                                                           conventions="vtk")),
                           ("minimal", dict(unlit="face"))):
            a = render(scene, cam, mode, (97, 61), cache=False, backend="numpy", **opts)
            for n in (2, 3):
                b = render(scene, cam, mode, (97, 61), cache=False, backend="compiled",
                           threads=n, **opts)
                assert b.options["threads"] == n
                assert_same(a, b, f"{name} {mode} {n} threads")
    scene, cam = build_scene("quad")
    monkeypatch.setenv("PIPELINE_THREADS", "2")
    assert render(scene, cam, "phong", (16, 16), cache=False).options["threads"] == 2
    for bad in (0, 65, 2.5, "2.5", True, "two"):
        with pytest.raises(ValueError, match="threads must be a whole number"):
            render(scene, cam, "phong", (16, 16), threads=bad)
    monkeypatch.setenv("PIPELINE_THREADS", "many")
    with pytest.raises(ValueError, match=r"\$PIPELINE_THREADS must be"):
        render(scene, cam, "phong", (16, 16))


def test_tiny_triangles_and_a_big_frame_are_the_same():
    """12,000 random sub-pixel triangles (most cover no pixel centre, many one), and a 20k-face
    sphere at 320 x 240 whose back faces the NumPy path rejects by hierarchical z."""
    rng = np.random.default_rng(5)
    n = 12000
    c = rng.uniform(-1, 1, (n, 1, 3)) * [1, 1, 0.3]
    v = (c + rng.normal(0, 0.004, (n, 3, 3))).reshape(-1, 3)
    tiny = Scene([Mesh(v, np.arange(3 * n).reshape(n, 3), material=Material(ks=0.6))],
                 [PointLight(position=(1, 2, 3))])
    cam = Camera.look_at((0, 0, 3), (0, 0, 0), fov=45)
    for mode, opts in (("zbuffer", {}), ("phong", dict(precision="float32")),
                       ("gouraud", dict(conventions="vtk"))):
        assert_same(*both(tiny, cam, mode, (160, 120), **opts), f"tiny {mode}")
    big, cam = build_scene("icosphere", tessellation=5)
    a, b = both(big, cam, "phong", (320, 240), precision="float32")
    assert a.stage("rasterize").counts["hidden_z_rejected"] > 0
    assert b.stage("rasterize").counts["fragments"] == int(b.coverage.sum())
    assert_same(a, b, "icosphere")


def test_substituted_shading_stages_fall_back_as_before():
    """Substituted shading stages: the raster and interpolation stages still run compiled; the
    frame is the NumPy path's."""
    scene, cam = build_scene("torus")
    opts = dict(overrides={"diffuse": core_shade.diffuse,
                           "specular_blinn": core_shade.specular_blinn,
                           "depth_test": core_depth.depth_test_less})
    a, b = both(scene, cam, "phong", (64, 48), **opts)
    assert_same(a, b, "raster + shading substituted")
    opts = dict(overrides={"diffuse": core_shade.diffuse}, precision="float32")
    a = render(scene, cam, "phong", (64, 48), cache=False, backend="numpy", **opts)
    b = render(scene, cam, "phong", (64, 48), cache=False, backend="compiled", **opts)
    assert b.stage("interpolate").backend == "compiled" and b.stage("lighting").backend == "core"
    assert_same(a, b, "shading substituted")


def test_stage_records_name_the_backend(monkeypatch):
    scene, cam = build_scene("sphere", tessellation=8)
    monkeypatch.setenv("PIPELINE_BACKEND", "numpy")
    f = render(scene, cam, "phong", (32, 32), cache=False)
    assert {r.name: r.backend for r in f.stages} == {
        "vertex": None, "clip": None, "project": None, "rasterize": "numpy", "depth": "numpy",
        "interpolate": "numpy", "lighting": "numpy", "shade": None, "output": "numpy"}
    assert f.options["backend"] == "numpy"
    f = render(scene, cam, "phong", (32, 32), cache=False, backend="auto")
    assert f.stage("rasterize").backend == f.stage("output").backend == "compiled"
    assert "[compiled]" in f.timings()
    assert f.options["backend"] == "compiled"
    again = render(scene, cam, "phong", (32, 32), backend="auto")   # (the stage cache)
    again = render(scene, cam, "phong", (32, 32), backend="auto")
    assert again.stage("rasterize").skipped and again.stage("rasterize").backend is None
    assert render(scene, cam, "zbuffer", (32, 32)).stage("lighting").backend is None
    monkeypatch.setenv("PIPELINE_BACKEND", "fast")
    with pytest.raises(ValueError, match=r"\$PIPELINE_BACKEND must be one of"):
        render(scene, cam, "phong", (32, 32))
    with pytest.raises(ValueError, match="backend must be one of"):
        render(scene, cam, "phong", (32, 32), backend="numba")


def test_float32_blinn_where_l_is_exactly_minus_v():
    """A quad seen from behind, lit by a directional light shining straight at an orthographic
    camera: l = -v exactly at every pixel, so |l + v|^2 = 2 + 2 l·v = 0 and n·l + n·v = 0. The
    highlight is 0 there (the half vector is 0), in float32 as in float64 — not 0 / 0."""
    v = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0.]])
    mesh = Mesh(v, np.array([[0, 1, 2], [0, 2, 3]]), normals=np.tile([0, 0, 1.0], (4, 1)),
                material=Material(ks=0.5, n=8))
    scene = Scene([mesh], [DirectionalLight(direction=(0, 0, -1))])
    cam = Camera.orthographic(eye=(0, 0, -3), target=(0, 0, 0), height=3)
    f64 = render(scene, cam, "phong", (16, 16), specular="blinn")
    for backend in ("numpy", "compiled"):
        f32 = render(scene, cam, "phong", (16, 16), specular="blinn", precision="float32",
                     backend=backend)
        assert (f32.face >= 0).sum() > 50 and f32.gbuffer.normal[:, 2].min() == 1.0
        assert np.isfinite(f32.terms["specular"]).all() and np.isfinite(f32.color).all()
        assert (f32.terms["specular"] == 0).all()
        np.testing.assert_array_equal(f32.rgb8(), f64.rgb8())


# -- without numba, or when compiling fails -------------------------------------------------------
def _run_python(*parts: str) -> dict:
    """Run the code ``parts`` (each dedented) in a fresh Python; its last line of output, JSON."""
    code = "\n".join(textwrap.dedent(p) for p in parts)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


PRELUDE = """
    import json, sys, warnings
    warnings.simplefilter("always")
    caught = []
    warnings.showwarning = lambda m, *a, **k: caught.append(str(m))
    from explorer.scenes import build_scene
    from pipeline import render
    scene, cam = build_scene("sphere", tessellation=8)
"""


def test_without_numba_numpy_runs_and_a_warning_says_why_once():
    res = _run_python("""
        import sys
        sys.modules["numba"] = None        # as if numba were not installed
    """, PRELUDE, """
        a = render(scene, cam, "phong", (32, 32), cache=False)
        b = render(scene, cam, "phong", (32, 32), cache=False, backend="auto")
        try:
            render(scene, cam, "phong", (32, 32), backend="compiled")
            forced = None
        except RuntimeError as e:
            forced = str(e)
        print(json.dumps({"backends": [a.stage("rasterize").backend,
                                       b.stage("interpolate").backend],
                          "warnings": caught, "forced": forced}))
    """)
    assert res["backends"] == ["numpy", "numpy"]
    assert len(res["warnings"]) == 1 and "numba is not installed" in res["warnings"][0]
    assert "backend='compiled' cannot run here: numba is not installed" in res["forced"]


def test_when_compiling_fails_numpy_runs_and_a_warning_says_why_once():
    res = _run_python(PRELUDE, """
        from numba.core.errors import TypingError
        from pipeline.fast.compiled import raster

        def broken(*args, **kwargs):
            raise TypingError("no implementation of the kernel for these types")

        raster.rasterize_and_resolve = broken
        a = render(scene, cam, "phong", (32, 32), cache=False)
        b = render(scene, cam, "phong", (32, 32), cache=False)
        print(json.dumps({"backends": [a.stage("rasterize").backend,
                                       b.stage("interpolate").backend],
                          "warnings": caught, "same": bool((a.rgb8() == b.rgb8()).all())}))
    """)
    assert res["backends"] == ["numpy", "numpy"] and res["same"]
    assert len(res["warnings"]) == 1
    assert "compiling raster.rasterize_and_resolve failed: TypingError" in res["warnings"][0]


# -- the kernels' disk cache ---------------------------------------------------------------------
def test_the_kernel_cache_is_a_private_folder_of_the_user(monkeypatch, tmp_path):
    """Never inside the package: NUMBA_CACHE_DIR when writable, else the user's cache folder,
    else a folder of the user's own in the temporary directory — refused when someone else
    may write in it (its files are code that will be loaded)."""
    import tempfile

    from pipeline.fast.compiled import jit

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "numba"))
    assert jit.cache_dir() == str(tmp_path / "numba")
    monkeypatch.delenv("NUMBA_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert jit.cache_dir() == str(tmp_path / "xdg" / "pipeline-explorer" / "numba")
    monkeypatch.setenv("NUMBA_CACHE_DIR", "/proc/no-such-folder")          # not writable
    monkeypatch.setenv("XDG_CACHE_HOME", "/proc/no-such-folder")
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    mine = tmp_path / f"pipeline-explorer-{os.getuid()}"
    assert jit.cache_dir() == str(mine / "numba")
    mine.chmod(0o777)                                   # others may write in it: not used
    assert jit.cache_dir() is None
    package = Path(compiled.__file__).parent
    assert not list(package.rglob("*.nbi")) and not list(package.rglob("*.nbc"))


@pytest.mark.skipif(os.getuid() == 0, reason="a normal user's case: tests/test_as_user.py runs "
                    "this test as an unprivileged uid")
def test_a_normal_user_without_a_home_gets_the_compiled_backend(tmp_path):
    """Run by a normal user with no home folder: the kernels are cached in a private folder of
    its own in the temporary directory, never next to the package, and work."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = {**os.environ, "HOME": "/nonexistent", "TMPDIR": str(tmp)}
    env.pop("NUMBA_CACHE_DIR", None)
    env.pop("XDG_CACHE_HOME", None)
    code = ("import json; from pipeline.fast import compiled; import numpy as np; "
            "m = compiled.load(); w = np.zeros(3, np.int64); v = np.zeros(3, bool); "
            "m['raster'].decode(np.full(3, 7, np.int64), 2, 0, True, w, v); "
            "print(json.dumps([compiled.cache_dir(), w.tolist()]))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         cwd=tmp, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    folder, winners = json.loads(out.stdout.strip().splitlines()[-1])
    assert folder == str(tmp / f"pipeline-explorer-{os.getuid()}" / "numba")
    assert winners == [3, 3, 3]
    assert list(Path(folder).rglob("*.nbi")), "nothing cached"
    assert (os.stat(Path(folder).parent).st_mode & 0o777) == 0o700
    assert not list(Path(compiled.__file__).parent.rglob("*.nbi")), "cached next to the source"
