"""The catalog of named scenes used by the CLI, the lessons, the grader and the benchmarks.

``build_scene(name, **params)`` returns ``(Scene, Camera)``. Names: quad, cube, cube-60, sphere,
icosphere, torus, overlap, ant, airplane, nut — or a path to any mesh file trimesh reads (framed
automatically). The pyvista meshes are read from the installed pyvista package (no download).
Every scene is lit by default with one directional "key" light from the upper left front,
unless ``lights`` is given.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from pipeline import Camera, DirectionalLight, Material, Mesh, PointLight, Scene

DEFAULT_MATERIAL = Material(color=(0.85, 0.55, 0.3), ka=0.1, kd=0.7, ks=0.4, n=32.0)


def rotation(axis: str, degrees: float) -> np.ndarray:
    """(4, 4) rotation about a coordinate axis (right-handed, column vectors)."""
    c, s = math.cos(math.radians(degrees)), math.sin(math.radians(degrees))
    m = np.eye(4)
    i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
    m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
    return m


def translation(t) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = t
    return m


# -- meshes ------------------------------------------------------------------------------------
def quad_mesh(size=2.0) -> Mesh:
    """Two triangles forming a square in the z = 0 plane, facing +z, sharing the diagonal."""
    h = size / 2
    v = [[-h, -h, 0], [h, -h, 0], [h, h, 0], [-h, h, 0]]
    return Mesh(v, [[0, 1, 2], [0, 2, 3]], normals=[[0, 0, 1]] * 4, name="quad")


def cube_mesh(size=1.0) -> Mesh:
    """A cube with 24 vertices (4 per face) so each face has its own flat normal."""
    h = size / 2
    verts, faces, normals = [], [], []
    for axis in range(3):
        for sign in (1, -1):
            n = np.zeros(3)
            n[axis] = sign
            u = np.zeros(3)
            u[(axis + 1) % 3] = 1
            w = np.cross(n, u)
            base = len(verts)
            for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                verts.append(h * (n + a * u + b * w))
                normals.append(n)
            faces += [[base, base + 1, base + 2], [base, base + 2, base + 3]]
    return Mesh(verts, faces, normals=normals, name="cube")


def uv_sphere(radius=1.0, tessellation=32) -> Mesh:
    """UV sphere: ``tessellation`` latitude bands and 2x that many longitude segments, with exact
    analytic normals (P / radius). About 8 * tessellation^2 triangles (112 -> 98,560)."""
    import trimesh

    tm = trimesh.creation.uv_sphere(radius=radius, count=[int(tessellation), 2 * int(tessellation)])
    v = np.asarray(tm.vertices)
    return Mesh(v, np.asarray(tm.faces), normals=v / radius, name="sphere")


def icosphere(radius=1.0, subdivisions=3) -> Mesh:
    import trimesh

    tm = trimesh.creation.icosphere(subdivisions=int(subdivisions), radius=radius)
    v = np.asarray(tm.vertices)
    return Mesh(v, np.asarray(tm.faces), normals=v / np.linalg.norm(v, axis=1, keepdims=True),
                name="icosphere")


def torus(major=1.0, minor=0.35, tessellation=48) -> Mesh:
    """Torus around the y axis with analytic normals."""
    nu, nv = int(tessellation), max(8, int(tessellation) // 2)
    u = np.linspace(0, 2 * np.pi, nu, endpoint=False)
    w = np.linspace(0, 2 * np.pi, nv, endpoint=False)
    U, V = np.meshgrid(u, w, indexing="ij")
    centre = np.stack([major * np.cos(U), np.zeros_like(U), major * np.sin(U)], axis=-1)
    normal = np.stack([np.cos(V) * np.cos(U), np.sin(V), np.cos(V) * np.sin(U)], axis=-1)
    verts = (centre + minor * normal).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a = i * nv + j
    b = ((i + 1) % nu) * nv + j
    c = ((i + 1) % nu) * nv + (j + 1) % nv
    d = i * nv + (j + 1) % nv
    faces = np.concatenate([np.stack([a, d, c], -1).reshape(-1, 3),
                            np.stack([a, c, b], -1).reshape(-1, 3)])
    return Mesh(verts, faces, normals=normal.reshape(-1, 3), name="torus")


def pyvista_mesh(name: str) -> Mesh:
    """A mesh that ships inside the installed pyvista package (ant, airplane, nut), loaded with
    trimesh, centred and scaled to fit the unit sphere."""
    import importlib.util

    spec = importlib.util.find_spec("pyvista")
    if spec is None or spec.origin is None:
        raise ValueError(f"scene {name!r} needs the pyvista package installed")
    path = Path(spec.origin).parent / "examples" / f"{name}.ply"
    return normalized(Mesh.load(path), name)


def normalized(mesh: Mesh, name: str | None = None) -> Mesh:
    """The mesh centred at the origin and scaled so its bounding sphere has radius 1."""
    v = mesh.vertices
    centre = (v.min(axis=0) + v.max(axis=0)) / 2
    radius = float(np.linalg.norm(v - centre, axis=1).max()) or 1.0
    return Mesh((v - centre) / radius, mesh.faces, normals=mesh.normals,
                material=mesh.material, name=name or mesh.name)


# -- scenes --------------------------------------------------------------------------------------
def key_light() -> DirectionalLight:
    return DirectionalLight(direction=(1.0, -1.0, -1.0))


def lit_scene(meshes, lights=None, eye=(0, 0, 4), target=(0, 0, 0), fov=30.0, near=0.1, far=100.0,
              ambient=(1, 1, 1)):
    """(Scene, Camera) around ``meshes``: meshes with the default Material get the catalog's,
    ``lights`` default to the key light, the camera looks from ``eye`` at ``target``."""
    for m in meshes:
        if m.material == Material():
            m.material = DEFAULT_MATERIAL
    scene = Scene(meshes=list(meshes), lights=list(lights) if lights is not None else [key_light()],
                  ambient=ambient)
    return scene, Camera.look_at(eye, target, fov=fov, near=near, far=far)


SCENES = ("quad", "cube", "cube-60", "sphere", "icosphere", "torus", "overlap",
          "ant", "airplane", "nut")


def build_scene(name: str, lights=None, tessellation: int | None = None, eye=None,
                material: Material | None = None):
    """(Scene, Camera) for a catalog name or a mesh file path.

    ``lights``: list of lights (default: one directional key light from the upper left front);
    ``tessellation``: for sphere (latitude bands; the poles on the y axis), torus (segments),
    icosphere (subdivisions); ``eye``: camera position
    (default per scene, looking at the origin); ``material``: applied to every mesh.
    """
    if name == "quad":
        meshes, e = [quad_mesh()], (0, 0, 4.5)
    elif name == "cube":
        meshes, e = [cube_mesh()], (0, 0, 3.5)
    elif name == "cube-60":
        # The cosine-law slide: a cube face-on to a light along -z, then the cube turned 60°
        # about y so the front face's normal is 60° from the light: it receives cos 60° = 1/2.
        m = cube_mesh()
        m.transform = rotation("y", 60)
        meshes, e = [m], (0, 0, 3.5)
        if lights is None:
            lights = [DirectionalLight(direction=(0, 0, -1))]
    elif name == "sphere":
        # As on the slides: seen from the side, its poles up and down (y), not pole-on (the
        # UV sphere is built around z, which from the default eye on +z is a bull's-eye).
        # (The vertices themselves are turned, so the mesh keeps an identity transform.)
        m = uv_sphere(tessellation=tessellation or 32)
        turn = rotation("x", -90)[:3, :3]  # +z -> +y
        meshes, e = [Mesh(m.vertices @ turn.T, m.faces, normals=m.normals @ turn.T,
                          name=m.name)], (0, 0, 4.0)
    elif name == "icosphere":
        meshes, e = [icosphere(subdivisions=tessellation or 3)], (0, 0, 4.0)
    elif name == "torus":
        m = torus(tessellation=tessellation or 48)
        m.transform = rotation("x", 35)
        meshes, e = [m], (0, 0, 5.0)
    elif name == "overlap":
        # Two interpenetrating cubes and a sphere: the z-buffer lesson. Drawn in list order, so
        # the minimal pipeline shows whichever was drawn last.
        a, b = cube_mesh(1.2), cube_mesh(1.2)
        a.transform = translation((-0.35, 0, 0)) @ rotation("y", 30)
        b.transform = translation((0.35, 0.1, -0.3)) @ rotation("x", 25) @ rotation("y", -20)
        s = uv_sphere(0.55, tessellation=24)
        s.transform = translation((0.0, -0.2, 0.45))
        a.material = Material(color=(0.9, 0.3, 0.25))
        b.material = Material(color=(0.25, 0.5, 0.9))
        s.material = Material(color=(0.3, 0.8, 0.35))
        a.name, b.name, s.name = "cube A", "cube B", "sphere"
        meshes, e = [a, b, s], (0.8, 1.2, 4.5)
    elif name in ("ant", "airplane", "nut"):
        meshes, e = [pyvista_mesh(name)], {"ant": (0.0, 2.0, 3.2), "airplane": (0.5, 1.5, 3.3),
                                            "nut": (2.0, 1.5, 2.5)}[name]
    else:
        path = Path(name)
        if path.suffix == "" and not path.exists():
            raise ValueError(f"unknown scene {name!r}: choose one of {', '.join(SCENES)} "
                             f"or give a mesh file path")
        meshes, e = [normalized(Mesh.load(path))], (0.0, 0.0, 4.0)
    if material is not None:
        for m in meshes:
            m.material = material
    return lit_scene(meshes, lights, eye if eye is not None else e)


def parse_light(spec: str):
    """A light from text: ``dir:dx,dy,dz[:r,g,b[:intensity]]`` or ``point:x,y,z[:r,g,b[:i]]``."""
    parts = spec.split(":")
    kind = parts[0].strip().lower()
    try:
        vec = [float(c) for c in parts[1].split(",")]
        color = [float(c) for c in parts[2].split(",")] if len(parts) > 2 else [1, 1, 1]
        intensity = float(parts[3]) if len(parts) > 3 else 1.0
    except (IndexError, ValueError):
        raise ValueError(f"bad light {spec!r}: use dir:dx,dy,dz[:r,g,b[:intensity]] or "
                         f"point:x,y,z[:r,g,b[:intensity]]") from None
    if kind in ("dir", "directional"):
        return DirectionalLight(direction=vec, color=color, intensity=intensity)
    if kind in ("point", "pos", "positional"):
        return PointLight(position=vec, color=color, intensity=intensity)
    raise ValueError(f"bad light kind {kind!r} in {spec!r}: use 'dir' or 'point'")
