"""The lecture's figures in a notebook: the same pictures as ``explorer compare | strip | grid``
and the app's lobe plot and pixel inspector, returned as objects Jupyter displays.

Every function takes a scene as a ``(Scene, Camera)`` pair or a catalog name (``"sphere"``,
``"torus"``, ... see ``explorer.scenes.SCENES``, or a mesh file path) and returns a ``Figure``:
Jupyter shows its picture; ``.save(path)`` writes the PNG; ``.array`` is the (H, W, 3) uint8
picture; what it was made from stays on it (``.comparison`` of ``compare``, ``.frames`` of
``strip``). The drawing is ``explorer.pictures`` (the CLI's), the lobe ``explorer.app.lobe`` and
the pixel story ``explorer.app.inspector`` (the app's): nothing here draws a second time.
"""
from __future__ import annotations

import io

import numpy as np

from pipeline import Camera, Frame, Scene
from pipeline.picture import Picture, Pictures, png_bytes

#: Panel sizes that keep each figure within a notebook's width (about 1,000 px).
COMPARE_SIZE, STRIP_SIZE, GRID_SIZE = (256, 256), (192, 192), (160, 160)


class Figure:
    """A picture for slides (a ``PIL.Image.Image`` in ``.image``), shown by Jupyter as PNG.
    ``.panels``: {name: (x0, y0, x1, y1)} of its image panels; ``.save(path)`` writes the PNG
    with them (``explorer.pictures.save_picture``); other keyword arguments become attributes."""

    def __init__(self, image, kind: str, **made_from):
        self.image, self.kind = image, kind
        for key, value in made_from.items():
            setattr(self, key, value)

    @property
    def array(self) -> np.ndarray:
        """(H, W, 3) uint8, top-down."""
        return np.asarray(self.image.convert("RGB"))

    @property
    def panels(self) -> dict:
        return dict(self.image.info.get("panels", {}))

    @property
    def width(self) -> int:
        return self.image.width

    @property
    def height(self) -> int:
        return self.image.height

    def save(self, path) -> None:
        from explorer.pictures import save_picture

        save_picture(self.image, path)

    def __array__(self, dtype=None, copy=None):
        a = self.array
        return a if dtype is None else a.astype(dtype)

    def _repr_png_(self) -> bytes:
        return png_bytes(self.array)

    def __repr__(self):
        return f"Figure({self.kind!r}, {self.width}x{self.height})"


def scene_and_camera(scene, camera=None, tessellation=None):
    """``(Scene, Camera)`` from a catalog name or mesh path (its camera unless ``camera`` is
    given), or from a Scene and a Camera."""
    if isinstance(scene, tuple) and len(scene) == 2 and camera is None:
        scene, camera = scene
    if camera is not None and not isinstance(camera, Camera):
        hint = f" (a mode is a keyword: mode={camera!r})" if isinstance(camera, str) else ""
        raise TypeError(f"the camera must be a Camera, got {camera!r}{hint}")
    if isinstance(scene, str):
        from explorer.scenes import build_scene

        built, default_camera = build_scene(scene, tessellation=tessellation)
        return built, camera if camera is not None else default_camera
    if not isinstance(scene, Scene):
        raise TypeError(f"scene must be a Scene or a catalog name such as 'sphere', got "
                        f"{type(scene).__name__}")
    if tessellation is not None:
        raise ValueError("tessellation applies to a catalog name (sphere, icosphere, torus), "
                         "not to a Scene")
    if not isinstance(camera, Camera):
        raise TypeError("give the camera too: compare(scene, camera), e.g. camera = "
                        "Camera.look_at(eye=(0, 0, 4), target=(0, 0, 0))")
    return scene, camera


def compare(scene, camera=None, mode: str = "phong", size=COMPARE_SIZE, *,
            conventions: str = "vtk", specular: str | None = None,
            amplify: float | None = None, scale: int = 1, title: str | None = None,
            cull_backfaces: bool = False, tessellation: int | None = None,
            shader=None) -> Figure:
    """engine | PyVista reference | amplified difference, labelled, the metrics underneath
    (``explorer compare``'s picture). ``conventions="vtk"`` (default) renders the engine with
    VTK's rules, so what remains is rounding; ``"textbook"`` shows the real differences between
    the lecture's model and VTK's. ``.comparison`` holds the numbers (``.metrics``, ``.depth``),
    the frame and the reference.

    With ``shader`` (a ``fragment`` function, a preset name such as ``"toon"``, or a shader
    file): your shader | the built-in model | difference instead (``explorer compare --shader``),
    ``.comparison`` then a ``ShaderComparison`` (``.metrics``, ``.shaded``, ``.builtin``)."""
    sc, cam = scene_and_camera(scene, camera, tessellation)
    if shader is not None:
        return compare_shader(sc, cam, shader, mode, size, specular or "blinn", amplify, scale)
    from explorer.pictures import compare_picture

    img = compare_picture(sc, cam, mode, tuple(size), conventions, specular, amplify, scale,
                          title, cull_backfaces)
    return Figure(img, "compare", comparison=img.info["comparison"])


def shader_function(shader):
    """(fragment function, its name) from a function, a preset name or a shader file path."""
    from pathlib import Path

    from explorer.shaders import PRESETS, load_preset
    from explorer.shaders.load import load_shader_file

    if callable(shader):
        return shader, getattr(shader, "__name__", "fragment")
    if isinstance(shader, str) and shader in PRESETS:
        return load_preset(shader), shader
    path = Path(shader)
    if path.suffix != ".py":
        raise ValueError(f"shader {shader!r}: give a fragment function, a preset "
                         f"({', '.join(PRESETS)}) or a .py file")
    return load_shader_file(path), path.name


def compare_shader(scene, camera, shader, mode="phong", size=COMPARE_SIZE, specular="blinn",
                   amplify=None, scale=1) -> Figure:
    """``compare(..., shader=...)``: the shader against the built-in model."""
    from explorer.shaders import compare as sc

    fn, name = shader_function(shader)
    c = sc.compare_shader(scene, camera, fn, mode, tuple(size), specular, amplify or 4.0)
    return Figure(sc.draw_shader_comparison(c, name, scale), "shader compare", comparison=c)


def strip(scene=None, camera=None, size=STRIP_SIZE, *, conventions: str = "textbook",
          specular: str | None = None, unlit: str = "face", scale: int = 1,
          title: str | None = None, tessellation: int | None = None) -> Figure:
    """The lecture's progression minimal | z-buffer | flat | Gouraud | Phong of one scene
    (``explorer strip``'s picture; default scene a coarse torus, as there). ``.frames``: the
    five Frames by mode."""
    from explorer.pictures import STRIP_SCENE, STRIP_TESSELLATION, strip_picture

    if scene is None:
        scene = STRIP_SCENE
        tessellation = STRIP_TESSELLATION if tessellation is None else tessellation
    sc, cam = scene_and_camera(scene, camera, tessellation)
    img = strip_picture(sc, cam, tuple(size), conventions, specular, unlit, scale, title)
    return Figure(img, "strip", frames=img.info["frames"])


def grid(scene="sphere", camera=None, ks=None, n=None, size=GRID_SIZE, *, mode: str = "phong",
         conventions: str = "textbook", specular: str | None = None, scale: int = 1,
         title: str | None = None, tessellation: int | None = None) -> Figure:
    """The material matrix: one row per k_s, one column per shininess n (``explorer grid``'s
    picture; defaults k_s 0.1, 0.4, 0.8 and n 4, 16, 64, 256). The scene's materials are left
    as they were."""
    from explorer.pictures import DEFAULT_KS, DEFAULT_N, grid_picture

    sc, cam = scene_and_camera(scene, camera, tessellation)
    img = grid_picture(sc, cam, tuple(size), DEFAULT_KS if ks is None else ks,
                       DEFAULT_N if n is None else n, mode, conventions, specular, scale, title)
    return Figure(img, "grid")


def lobe(n: float = 32.0, specular: str = "blinn", size=(760, 320)) -> Figure:
    """The specular lobe for shininess ``n``: cos^n against the angle, and the polar lobe, with a
    few reference exponents behind it (the app's "Specular lobe" tab). ``specular``: ``blinn``
    (n·h) or ``phong`` (v·r)."""
    from PIL import Image

    from explorer.app.lobe import lobe_png

    if specular not in ("blinn", "phong"):
        raise ValueError(f"specular must be 'blinn' or 'phong', got {specular!r}")
    data = lobe_png(float(n), specular, width_px=int(size[0]), height_px=int(size[1]))
    return Figure(Image.open(io.BytesIO(data)).convert("RGB"), "lobe", n=float(n),
                  specular=specular)


class Story:
    """The story of one pixel as the app's pixel inspector shows it (HTML tables: every
    fragment and its depth-test verdict, n, l, v, h, r, each dot product and term per light);
    ``str()`` is the text of ``Frame.explain``; ``.story`` the ``PixelStory``."""

    def __init__(self, story):
        self.story = story

    def _repr_html_(self) -> str:
        from explorer.app.inspector import story_html

        return story_html(self.story)

    def __str__(self):
        return str(self.story)

    def __repr__(self):
        return str(self.story)


def story(frame: Frame, x: int, y: int) -> Story:
    """The story of pixel (x, y) of ``frame`` (column x, row y from the top), as the app's pixel
    inspector shows it."""
    if not (0 <= int(x) < frame.width and 0 <= int(y) < frame.height):
        raise ValueError(f"pixel ({x}, {y}) is outside the {frame.width}x{frame.height} image")
    return Story(frame.explain(int(x), int(y)))


def row(*items, titles=None, zoom: int = 1) -> Pictures:
    """Pictures side by side: Frames (their final image), buffer pictures (``frame.show(...)``),
    Figures or (H, W, 3) uint8 arrays; ``titles`` name them in the captions."""
    titles = list(titles) if titles is not None else [None] * len(items)
    if len(titles) != len(items):
        raise ValueError(f"{len(items)} pictures but {len(titles)} titles")
    out = Pictures()
    for item, title in zip(items, titles):
        if isinstance(item, Frame):  # its final image, named by its mode
            pic = item.show(zoom=zoom)
            pic.name, pic.note = f"{item.mode} {item.width}x{item.height}", ""
        elif isinstance(item, Picture):
            pic = Picture(item.array, item.name, item.range, item.note, item.colormap, zoom)
        else:
            pic = Picture(np.asarray(item), "", zoom=zoom)
        if title is not None:
            pic.name = str(title)
        out.append(pic)
    return out
