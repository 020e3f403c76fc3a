"""The benchmark's machinery (a tiny --smoke preset, no timing assertions) and the analytic
ground truth it measures errors against."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from explorer.bench import run as bench
from explorer.reference.analytic import box_filter, true_sphere
from pipeline import Camera, DirectionalLight, Material, PointLight, Scene, render


def _check_outputs(res, out, preset="smoke"):
    data = json.loads((out / f"bench-{preset}.json").read_text())
    assert data["meta"]["cores"] >= 1 and data["meta"]["date"]
    md = (out / f"bench-{preset}.md").read_text()
    for title in ("Headline", "Scaling", "price of every skip", "Depth precision", "Sweep"):
        assert title in md
    for name in ("pareto", "convergence", "scaling", "depth"):
        assert (out / f"{preset}-{name}.png").stat().st_size > 1000
    rows = data["sweep"]["engine"]
    cfg = bench.PRESETS[preset]
    assert len(rows) == (len(cfg["modes"]) * len(cfg["tessellations"]) * len(cfg["sizes"])
                         * len(cfg["precisions"]) * len(cfg["ss"]))
    for r in rows:
        assert r["ms"] > 0 and math.isfinite(r["err"]) and r["err"] >= 0
    return data


def test_bench_smoke_without_reference(tmp_path):
    res = bench.run_bench("smoke", out_dir=tmp_path, reference=False, progress=False,
                          log=lambda m: None)
    data = _check_outputs(res, tmp_path)
    h = data["headline"]
    assert h["update"]["material_ms"] > 0 and h["big"]["peak_mb"] > 0
    assert {r["scene"] for r in data["skips"]} == {"sphere"}
    assert data["depth"][0]["zfight_share"]["engine"] == 0.0
    # finer tessellation is closer to the true sphere (phong, k=1, float64)
    ph = sorted((r for r in data["sweep"]["engine"] if r["mode"] == "phong" and r["ss"] == 1
                 and r["precision"] == "float64"), key=lambda r: r["triangles"])
    assert ph[-1]["interior_mean"] < ph[0]["interior_mean"]


@pytest.mark.reference
def test_bench_smoke_with_pyvista(tmp_path):
    res = bench.run_bench("smoke", out_dir=tmp_path, progress=False, log=lambda m: None)
    data = _check_outputs(res, tmp_path)
    assert data["sweep"]["pyvista"], "PyVista rows missing"
    assert "pyvista cull=False" in data["headline"]["ms"]
    assert data["headline"]["engine_vs_pyvista_image"]["max_abs"] <= 2


def test_bench_is_registered_on_the_cli():
    from explorer.bench.cli import cmd_bench
    from explorer.cli import build_parser

    args = build_parser().parse_args(["bench", "--smoke", "--parts", "depth", "--no-plots"])
    assert args.preset == "smoke" and args.func is cmd_bench
    assert build_parser().parse_args(["bench"]).preset == "quick"


def test_bench_rejects_unknown_preset_and_part(tmp_path):
    with pytest.raises(ValueError):
        bench.run_bench("nope", out_dir=tmp_path)
    with pytest.raises(ValueError):
        bench.run_bench("smoke", parts=("sweep", "bogus"), out_dir=tmp_path)


# ---------------------------------------------------------------------------------------------
def _scene(light, material=Material(color=(0.8, 0.5, 0.3), ka=0.1, kd=0.7, ks=0.4, n=16.0)):
    from explorer.scenes import uv_sphere
    m = uv_sphere(1.0, 8)
    m.material = material
    return Scene(meshes=[m], lights=[light], ambient=(1, 1, 1))


@pytest.mark.parametrize("spec", ["blinn", "phong"])
def test_analytic_centre_pixel_by_hand(spec):
    """Orthographic camera down -z, directional light along -z: the centre of the sphere's
    image has n = l = v = (0, 0, 1): L = ka C + kd C + ks Cs."""
    scene = _scene(DirectionalLight(direction=(0, 0, -1)))
    cam = Camera.orthographic((0, 0, 5), (0, 0, 0), height=3.0)
    t = true_sphere((0, 0, 0), 1.0, scene, cam, (31, 31), specular=spec)
    C = np.array([0.8, 0.5, 0.3])
    expect = np.clip(0.1 * C + 0.7 * C + 0.4, 0, 1)
    np.testing.assert_allclose(t.color[15, 15], expect, atol=1e-12)
    assert abs(t.depth[15, 15] - (4.0 - 0.1) / (100 - 0.1)) < 1e-9  # orthographic: linear depth
    assert t.coverage[0, 0] == 0 and t.depth[0, 0] == 1.0
    # the silhouette: radius 1 of height 3 over 31 rows, about pi * (31/3)^2 pixels
    assert abs(t.mask.sum() - math.pi * (31 / 3) ** 2) < 40


def test_analytic_agrees_with_a_fine_engine_sphere():
    """The engine's Phong of a 7680-triangle sphere is within a fraction of a level of the truth
    (perspective camera, point light with attenuation)."""
    from explorer.metrics import compare_images
    from explorer.scenes import uv_sphere

    light = PointLight(position=(2, 2.5, 4), attenuation=(1, 0.05, 0.01))
    scene = _scene(light)
    scene.meshes[0] = uv_sphere(1.0, 32)
    scene.meshes[0].material = Material(color=(0.8, 0.5, 0.3), ka=0.1, kd=0.7, ks=0.4, n=16.0)
    cam = Camera.look_at((0, 0, 4), (0, 0, 0), fov=35)
    for spec in ("blinn", "phong"):
        f = render(scene, cam, "phong", (96, 96), specular=spec)
        t = true_sphere((0, 0, 0), 1.0, scene, cam, (96, 96), specular=spec)
        m = compare_images(f.color, t.color, f.depth < 1, t.mask)
        assert m.mean_abs < 0.2 and m.max_abs <= 4, m.summary()
        both = (f.depth < 1) & t.mask
        assert np.abs(f.depth - t.depth)[both].max() < 1e-3


def test_analytic_supersampling_is_the_box_filter_of_the_fine_grid():
    scene = _scene(PointLight(position=(1, 2, 3)))
    cam = Camera.look_at((0, 0, 4), (0, 0, 0), fov=40)
    fine = true_sphere((0, 0, 0), 1.0, scene, cam, (48, 36), samples=1)
    coarse = true_sphere((0, 0, 0), 1.0, scene, cam, (16, 12), samples=3)
    np.testing.assert_allclose(box_filter(fine.color, 3), coarse.color, atol=1e-12)
    np.testing.assert_allclose(box_filter(fine.coverage, 3), coarse.coverage, atol=1e-12)
