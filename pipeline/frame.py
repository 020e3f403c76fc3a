"""The Frame: every buffer a render produced, and the story of any pixel.

All images are TOP-DOWN, shape (H, W, ...): ``frame.color[y, x]`` is column x of row y, row 0 at
the top. Background = pixels no fragment survived at. Full-image buffers are built on first
access from the compact per-visible-pixel arrays (deferred shading only shades visible pixels;
building, say, the per-light specular image costs nothing until someone looks at it).
"""
from __future__ import annotations

from dataclasses import dataclass, field

from functools import partial

import numpy as np

from . import output


@dataclass
class StageRecord:
    """One stage of one render: ``name``, wall time ``ms``, ``counts`` (what it processed), and
    ``skipped``: None if it ran, else the reason it did not (e.g. cached). ``notes`` list work
    inside the stage that was skipped or worth knowing (e.g. "specular not computed: k_s = 0").
    ``backend``: for the stages with a fast stand-in (rasterize, depth, interpolate, lighting),
    which implementation ran — "core" (the readable stage module: a substituted stage),
    "numpy" (``pipeline/fast``) or "compiled" (``pipeline/fast/compiled``); None otherwise."""

    name: str
    ms: float
    counts: dict
    skipped: str | None = None
    notes: list = field(default_factory=list)
    backend: str | None = None

    def __str__(self):
        what = f"skipped ({self.skipped})" if self.skipped else f"{self.ms:8.2f} ms"
        if self.backend and not self.skipped:
            what += f" [{self.backend}]"
        counts = ", ".join(f"{k}={v}" for k, v in self.counts.items())
        extra = "".join(f"\n      - {n}" for n in self.notes)
        return f"{self.name:<12} {what}  {counts}{extra}"


class LazyTerms(dict):
    """dict of term images (H, W, 3) float64, built on first access. Keys: "ambient",
    "diffuse", "specular" (sums over lights), "diffuse[i]", "specular[i]" (light i)."""

    def __init__(self, builders: dict):
        super().__init__()
        self._builders = builders

    def __getitem__(self, key):
        if not dict.__contains__(self, key):
            if key not in self._builders:
                raise KeyError(f"no term {key!r}; terms: {list(self._builders)}")
            dict.__setitem__(self, key, self._builders[key]())
        return dict.__getitem__(self, key)

    def __contains__(self, key):
        return key in self._builders

    def __iter__(self):
        return iter(self._builders)

    def __len__(self):
        return len(self._builders)

    def keys(self):
        return self._builders.keys()

    def items(self):
        return [(k, self[k]) for k in self._builders]

    def values(self):
        return [self[k] for k in self._builders]


class Frame:
    """Result of ``render``. Buffers (all top-down, H x W):

    - ``color``    (H, W, 3) float64 linear RGB in [0, 1]; background = scene.background.
      (Read-only, like every buffer: copy before editing.)
    - ``depth``    (H, W) float64 window depth in [0, 1] (0 = near plane); 1.0 where nothing drawn.
    - ``face``     (H, W) int64 id of the visible triangle in the scene's concatenated faces
      (mesh 0's faces first); -1 background.
    - ``mesh``     (H, W) int64 index of the visible mesh in scene.meshes; -1 background.
    - ``coverage`` (H, W) int64 fragments generated at the pixel before the depth test (overdraw;
      back faces included unless culled); 0 background.
    - ``bary``     (H, W, 3) float64 perspective-correct barycentrics of the visible fragment in
      its face (sum to 1); 0 background.
    - ``normal``   (H, W, 3) float64 world-space unit interpolated vertex normal (as given by the
      mesh, before any two-sided flip); 0 background.
    - ``position`` (H, W, 3) float64 world-space position of the visible fragment; 0 background.
    - ``front``    (H, W) bool the visible triangle is counter-clockwise on screen; False bg.
    - ``terms``    dict of (H, W, 3) float64, unclamped: "ambient", "diffuse", "specular" and per
      light "diffuse[i]", "specular[i]"; 0 background (and where a term was not computed). With
      a shader, also "shader": its output brought to the pixels (per face, interpolated per
      vertex, per pixel); the built-in terms are then not computed (0).
    Per vertex (V = the scene's concatenated vertices): ``vertices`` dict "clip" (V, 4), "ndc"
    (V, 3), "window" (V, 3) float64 (window: x, y pixels with y UP, z depth; rows of vertices
    behind the eye hold 0 — their triangles were clipped); with a vertex shader also "world_in",
    "normal_in" (its inputs) and "world", "normal" (its output), (V, 3) float64 world space.
    Per face (F,): ``triangles`` dict of
    bool "culled", "clipped", "degenerate", "offscreen" (entirely outside the view frustum),
    "no_pixel_centre" (covers no pixel centre), "visible" (wins at least one pixel).
    ``stages`` list of StageRecord; ``options`` the render options used.
    ``scatter``: the function that builds those full images from the per-visible-pixel values,
    ``(size, pix, values, background) -> (H, W, ...)`` float64: ``scatter_image``, or the
    compiled backend's equal one, which the engine passes.
    """

    def __init__(self, size, scene, camera, mode, g, raster, vert, proj, clip_out, terms,
                 state, options, fns, specular_stage, records, scatter=None):
        self.size = size
        self.width, self.height = size
        self.mode = mode
        self.camera = camera
        self.options = options
        self.stages = records
        self.scene_state = state                    # (lights, materials, I_a) at render time
        self.background = np.asarray(scene.background, dtype=np.float64)
        self.mesh_names = [m.name for m in scene.meshes]
        #: The stages' outputs, as the pixel inspector (``explain``) reads them: VertexOut,
        #: ClipOut, Projected, DepthOut, GBuffer (P visible pixels).
        self.vertex_out, self.clip_out, self.projected = vert, clip_out, proj
        self.depth_out, self.gbuffer = raster, g
        #: The stage table the render used (``pipeline.stages``) and the specular stage's name.
        self.stage_functions, self.specular_stage = fns, specular_stage
        #: The shading stage's terms at the visible pixels (P, 3) (see ``shade.run_shade``).
        self.pixel_terms = terms
        #: With a shader: per mesh on screen, dict(mesh, sites (ShadingSites), rgb (K, 3) float64
        #: the shader's output at them, group (the lighting stage's SiteGroup: how sites map to
        #: pixels)); else [].
        self.shader_sites = [
            {"mesh": int(vert.mesh_of(g.face[grp.sel][0])), "sites": s, "rgb": rgb, "group": grp}
            for grp, s, rgb in terms.get("shader_sites", ())]
        self._memo = {}
        n = len(terms["diffuse"])
        # (The builders do not refer to the frame: no reference cycle keeps it alive.)
        self._scatter = scatter or scatter_image
        image = partial(self._scatter, size, g.pix)
        builders = {"ambient": lambda: image(terms["ambient"]),
                    "diffuse": lambda: image(_sum(terms["diffuse"], len(g.pix))),
                    "specular": lambda: image(_sum(terms["specular"], len(g.pix)))}
        for i in range(n):
            builders[f"diffuse[{i}]"] = (lambda i=i: image(terms["diffuse"][i]))
            builders[f"specular[{i}]"] = (lambda i=i: image(terms["specular"][i]))
        if "shader" in terms:
            builders["shader"] = lambda: image(terms["shader"])
        self.terms = LazyTerms(builders)
        #: (P, 3) the colour of every visible pixel, clamped to [0, 1] (composed now: it is
        #: always needed).
        self.pixel_color = output.compose(terms)

    # -- full-image buffers ------------------------------------------------------------------
    def _image(self, values, background=0.0):
        """Scatter per-visible-pixel values (P, ...) into a top-down (H, W, ...) float64 image.
        ``values`` None means a term that was not computed: exactly 0, shape (H, W, 3)."""
        return self._scatter(self.size, self.gbuffer.pix, values, background)

    def _lazy(self, name, make):
        if name not in self._memo:
            arr = make()
            arr.flags.writeable = False
            self._memo[name] = arr
        return self._memo[name]

    @property
    def color(self):
        return self._lazy("color", lambda: self._image(self.pixel_color,
                                                       background=self.background))

    @property
    def depth(self):
        return self._lazy("depth", lambda: self._image(self.gbuffer.depth, background=1.0))

    @property
    def face(self):
        def make():
            img = np.full(self.width * self.height, -1, dtype=np.int64)
            img[self.gbuffer.pix] = self.gbuffer.face
            return img.reshape(self.height, self.width)
        return self._lazy("face", make)

    @property
    def mesh(self):
        def make():
            img = np.full(self.width * self.height, -1, dtype=np.int64)
            img[self.gbuffer.pix] = self.vertex_out.mesh_of(self.gbuffer.face)
            return img.reshape(self.height, self.width)
        return self._lazy("mesh", make)

    @property
    def coverage(self):
        return self._lazy("coverage", lambda: self.depth_out.coverage.reshape(
            self.height, self.width).copy())

    @property
    def bary(self):
        return self._lazy("bary", lambda: self._image(self.gbuffer.bary))

    @property
    def normal(self):
        return self._lazy("normal", lambda: self._image(self.gbuffer.normal))

    @property
    def position(self):
        return self._lazy("position", lambda: self._image(self.gbuffer.world()))

    @property
    def front(self):
        def make():
            img = np.zeros(self.width * self.height, dtype=bool)
            img[self.gbuffer.pix] = self.gbuffer.front
            return img.reshape(self.height, self.width)
        return self._lazy("front", make)

    @property
    def vertices(self):
        p = self.projected
        clip = self.vertex_out.clip
        w = clip[:, 3:4]
        ndc = np.divide(clip[:, :3], w, out=np.zeros((len(clip), 3)), where=w > 0)
        out = {"clip": clip, "ndc": ndc, "window": p.window}
        v = self.vertex_out
        if v.world_in is not None:      # a vertex shader: its inputs and its output
            out.update(world_in=v.world_in, normal_in=v.normal_in, world=v.world,
                       normal=v.normal)
        return out

    @property
    def triangles(self):
        def make():
            fl = dict(self.depth_out.flags)
            fl["no_pixel_centre"] = fl.pop("outside")
            fl.pop("back")
            vis = np.zeros(len(self.vertex_out.faces), dtype=bool)
            vis[self.gbuffer.face] = True
            fl["visible"] = vis
            return fl
        if "triangles" not in self._memo:
            self._memo["triangles"] = make()
        return self._memo["triangles"]

    def rgb8(self) -> np.ndarray:
        """(H, W, 3) uint8: the colour clamped and rounded half up (not truncated). Built from
        the visible pixels directly (no float image); read-only, computed once. A view with a
        pixel stride of 4 bytes (``np.ascontiguousarray`` gives packed rows if needed)."""
        def make():
            # Filled as one little-endian RGBX word per pixel (output.pack_rgb8); the result is
            # the (H, W, 3) view of its first three bytes (pixel stride 4).
            bg = output.to_rgb8(self.background).astype(np.uint32)
            img = np.full(self.width * self.height, bg[0] | bg[1] << 8 | bg[2] << 16,
                          dtype="<u4")
            # (The visible mask, whose True entries are the pixels ``pix`` in order, scatters
            # ~1.4x faster than the index array.)
            vis = self.depth_out.visible
            at = vis if vis is not None and len(self.gbuffer.pix) == \
                self.depth_out.counts.get("covered_pixels") else self.gbuffer.pix
            img[at] = output.pack_rgb8(self.pixel_color)
            return img.view(np.uint8).reshape(self.height, self.width, 4)[..., :3]
        return self._lazy("rgb8", make)

    def stage(self, name: str) -> StageRecord:
        for r in self.stages:
            if r.name == name:
                return r
        raise KeyError(f"no stage {name!r}; stages: {[r.name for r in self.stages]}")

    def timings(self) -> str:
        """The stage records as a table (one line per stage)."""
        return "\n".join(str(r) for r in self.stages)

    def explain(self, x: int, y: int):
        """The story of pixel (x, y) (column x, row y from the TOP): every fragment that reached
        it with its depth-test verdict, and for the visible one every vector and term.
        Returns a ``PixelStory`` (``str()`` for text, ``.to_dict()`` for JSON)."""
        from .explain import explain_pixel
        return explain_pixel(self, int(x), int(y))

    def __repr__(self):
        return (f"Frame({self.mode}, {self.width}x{self.height}, "
                f"{len(self.gbuffer.pix)} visible pixels)")

    # -- in a notebook -------------------------------------------------------------------------
    def show(self, *buffers: str, vrange=None, zoom: int = 1):
        """A buffer as a picture, drawn as the lesson app draws it: ``frame.show("depth")``
        (default "color"; any name of ``pipeline.view.buffer_names(frame)``). Jupyter shows it
        with a caption: what the colours mean and the range in use (default: the buffer's own,
        e.g. depth min..max; ``vrange=(lo, hi)`` fixes it). Several names give a row of pictures.
        ``zoom`` enlarges the view (nearest neighbour); ``.array`` and ``.save(path)`` are the
        picture's exact pixels. See ``pipeline.picture``."""
        from .picture import show
        return show(self, *buffers, vrange=vrange, zoom=zoom)

    def _repr_png_(self) -> bytes:
        """Jupyter shows a Frame as its final image (``rgb8()``, pixel for pixel)."""
        from .picture import png_bytes
        return png_bytes(self.rgb8())


def scatter_image(size, pix, values, background=0.0):
    """``Frame._image``: ``values`` (P, ...) at the visible pixels ``pix`` of a (W, H) image."""
    width, height = size
    if values is None:
        return np.zeros((height, width, 3))
    values = np.asarray(values)
    tail = values.shape[1:]
    img = np.empty((width * height,) + tail, dtype=np.float64)
    img[...] = background
    if len(values):
        img[pix] = values
    return img.reshape((height, width) + tail)


def _sum(parts, count):
    total = np.zeros((count, 3))
    for p in parts:
        if p is not None:
            total += p
    return total
