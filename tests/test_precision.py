"""float32 shading far from the world origin: within one 8-bit level of float64."""
import numpy as np
import pytest
import trimesh

from pipeline import Camera, DirectionalLight, Material, Mesh, PointLight, Scene, render


@pytest.mark.parametrize("T", [0.0, 1e4, 1e5, 1e6, -1e6])
def test_float32_stays_within_one_level_of_float64_far_from_the_origin(T):
    """The issue's reproduction: the scene and the camera translated by T. Formed from
    float32 world positions, l and v lost their digits (31 levels off at 1e6); formed relative
    to the eye in float64 first, they keep them."""
    ico = trimesh.creation.icosphere(subdivisions=3)
    m = Mesh(ico.vertices + T, ico.faces, normals=ico.vertices,
             material=Material(color=(0.8, 0.5, 0.3), ka=0.1, kd=0.6, ks=0.5, n=40))
    s = Scene([m], [DirectionalLight((-0.4, -0.6, -0.7)),
                    PointLight(position=(2 + T, 3 + T, 2 + T))])
    c = Camera.look_at(eye=(T, T, 3 + T), target=(T, T, T), fov=35)
    for mode in ("flat", "gouraud", "phong"):
        for conventions in ("textbook", "vtk"):
            a = render(s, c, mode, (160, 120), cache=False, conventions=conventions)
            b = render(s, c, mode, (160, 120), cache=False, conventions=conventions,
                       precision="float32")
            assert b.gbuffer.position.dtype == np.float32
            diff = np.abs(a.rgb8().astype(int) - b.rgb8().astype(int)).max()
            assert diff <= 1, (mode, conventions, diff)
            # the G-buffer's world positions too: float32 relative to the eye, not world
            err = np.abs(a.position - b.position)[a.face >= 0].max()
            assert err < 1e-5, (mode, err)


def test_substituted_shading_stages_get_world_positions_in_float32():
    """A substituted shading stage is called with world positions and the scene's own lights,
    in float32 too (only the engine's own lighting works relative to the eye)."""
    from explorer.scenes import build_scene
    from pipeline import shade
    seen = []

    def light_vector(P, light):
        seen.append((P.dtype, np.abs(P).max(), light))
        return shade.light_vector(P, light)

    bulb = PointLight((2, 3, 4))
    s, c = build_scene("sphere", lights=[bulb])
    for mode in ("flat", "gouraud", "phong"):
        a = render(s, c, mode, (64, 64), precision="float32",
                   overrides={"light_vector": light_vector}).rgb8().astype(int)
        b = render(s, c, mode, (64, 64), overrides={"light_vector": light_vector}
                   ).rgb8().astype(int)
        assert np.abs(a - b).max() <= 1, mode
    assert all(light is bulb for _, _, light in seen)
    assert all(m < 1.5 for _, m, _ in seen)        # on the unit sphere, not eye-relative
