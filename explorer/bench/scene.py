"""What the frame benchmarks render: the UV sphere lit by one point light (``sphere_scene``), and
PyVista's steady-state frame of a scene (``PyVistaFrame``: the mesh uploaded once, then
``render()`` + ``screenshot()`` per frame), the peer the engine's frame is timed against."""
from __future__ import annotations

import contextlib
import os

import numpy as np

from pipeline import Camera, Material, PointLight, Scene

#: The benchmark's light and material: one point light up and to the right of the eye, the
#: catalog's default material (k_s = 0.4, n = 32: a visible highlight).
LIGHT = PointLight(position=(2.0, 2.5, 4.0))
EYE = (0.0, 0.0, 4.0)


def sphere_scene(tessellation: int, material: Material | None = None, lights=None):
    """(Scene, Camera): the UV sphere (radius 1 at the origin, ``scenes.uv_sphere``: poles on z,
    seen pole-on from ``EYE``) lit by ``LIGHT``. Kept as it is so that figures stay comparable
    across runs; the catalog's "sphere" is the same mesh turned to be seen from the side."""
    from explorer.scenes import lit_scene, uv_sphere

    mesh = uv_sphere(tessellation=tessellation)
    if material is not None:
        mesh.material = material
    return lit_scene([mesh], list(lights) if lights is not None else [LIGHT], eye=EYE)


class PyVistaFrame:
    """A PyVista off-screen plotter showing one engine ``Scene`` (one actor per mesh, world-space
    vertices and normals, exact material, the scene's lights as VTK scene lights, point lights
    with a 90 deg cone = not a spotlight), no anti-aliasing, the engine's camera. ``frame()``
    renders and reads the colour back (``render()`` + ``screenshot()``): one PyVista frame."""

    def __init__(self, scene: Scene, camera: Camera, size, cull_backfaces=False):
        import pyvista as pv
        import vtk

        w, h = size
        from explorer.reference import environment, polydata

        # headless EGL unless the user chose a window class
        with environment("VTK_DEFAULT_OPENGL_WINDOW",
                  os.environ.get("VTK_DEFAULT_OPENGL_WINDOW") or "vtkEGLRenderWindow"):
            self.pl = pl = pv.Plotter(off_screen=True, window_size=(w, h), lighting="none")
        pl.ren_win.SetMultiSamples(0)
        pl.renderer.SetUseFXAA(False)
        pl.renderer.RemoveAllLights()
        pl.renderer.SetAutomaticLightCreation(False)
        pl.renderer.SetBackground(*scene.background)
        self._keep = []
        for mesh in scene.meshes:
            T = mesh.transform
            pts = mesh.vertices @ T[:3, :3].T + T[:3, 3]
            nrm = mesh.vertex_normals @ np.linalg.inv(T[:3, :3])
            nrm = nrm / np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
            poly = polydata(pts, mesh.faces, point_normals=nrm)    # (the reference's own)
            mapper = vtk.vtkPolyDataMapper()
            mapper.SetInputData(poly)
            mapper.ScalarVisibilityOff()
            actor = vtk.vtkActor()
            actor.SetMapper(mapper)
            prop = actor.GetProperty()
            m = mesh.material
            prop.SetInterpolationToPhong()
            prop.SetAmbient(m.ka)
            prop.SetAmbientColor(*(np.asarray(scene.ambient) * m.color))
            prop.SetDiffuse(m.kd)
            prop.SetDiffuseColor(*m.color)
            prop.SetSpecular(m.ks)
            prop.SetSpecularColor(*m.specular_color)
            prop.SetSpecularPower(m.n)
            prop.SetBackfaceCulling(bool(cull_backfaces))
            pl.renderer.AddActor(actor)
            self._keep += [poly, mapper, actor]
        for light in scene.lights:
            L = vtk.vtkLight()
            L.SetLightTypeToSceneLight()
            L.SetColor(*light.color)
            L.SetIntensity(light.intensity)
            if isinstance(light, PointLight):
                L.SetPositional(True)
                L.SetConeAngle(90.0)
                L.SetPosition(*light.position)
                L.SetFocalPoint(*(np.asarray(light.position) + (0, 0, -1)))
                L.SetAttenuationValues(*light.attenuation)
            else:
                L.SetPositional(False)
                L.SetPosition(*(-np.asarray(light.direction)))
                L.SetFocalPoint(0, 0, 0)
            pl.renderer.AddLight(L)
            self._keep.append(L)
        c = pl.renderer.GetActiveCamera()
        c.SetPosition(*camera.eye)
        c.SetFocalPoint(*camera.target)
        c.SetViewUp(*camera.up)
        c.SetViewAngle(camera.fov)
        c.SetClippingRange(camera.near, camera.far)
        pl.renderer.camera_set = True
        pl.show(auto_close=False)  # first frame: shader compile

    def frame(self):
        self.pl.render()
        return self.pl.screenshot(return_img=True)

    def close(self):
        with contextlib.suppress(Exception):
            self.pl.close()
