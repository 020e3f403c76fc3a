"""The story of one pixel (``Frame.explain``), in the spirit of RenderDoc's pixel history.

1. Every triangle whose coverage test passes at the pixel centre, in draw order, with its depth
   and the depth-test verdict at the moment it was drawn (z-buffer), or "written" (minimal
   pipeline, no test). Back faces removed by culling are listed too, as culled.
2. For the visible fragment: face, barycentrics, depth, position, normal, and — at every shading
   site of the mode (the pixel for Phong, the face centroid for flat, the three vertices for
   Gouraud) — n, l, v, h, r, each dot product and each term, per light.

It re-derives the fragments with the same stage functions the render used (exact integer edge
tests), for this one pixel, vectorised over triangles: no fragment list is stored per frame.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import shade
from .clip import MAX_SUB
from .project import SUBPIXEL, setup_triangles, simple_triangles, window_cm
from .rasterize import counter_clockwise, depth_planes


@dataclass
class PixelStory:
    """``fragments``: list of dicts (draw order) with face, mesh, depth, verdict; ``visible``:
    dict of the visible fragment's buffers or None; ``sites``: list of shading sites, each with
    position, n, v and per-light vectors / dot products / terms; ``terms``: the pixel's terms as
    the engine computed them (RGB lists); ``color`` and ``rgb8`` the final values."""

    x: int
    y: int
    mode: str
    fragments: list = field(default_factory=list)
    visible: dict | None = None
    sites: list = field(default_factory=list)
    terms: dict = field(default_factory=dict)
    color: list | None = None
    rgb8: list | None = None
    note: str = ""

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in ("x", "y", "mode", "fragments", "visible", "sites",
                                              "terms", "color", "rgb8", "note")}

    def _repr_pretty_(self, p, cycle):  # IPython / Jupyter show the story as text
        p.text(f"PixelStory({self.x}, {self.y})" if cycle else str(self))

    def __str__(self):
        out = [f"pixel ({self.x}, {self.y}) — mode {self.mode}"]
        if not self.fragments:
            out.append("  no fragment reached this pixel: background")
        for f in self.fragments:
            out.append(f"  fragment of face {f['face']} ({f['mesh']}), depth {f['depth']:.9f}: "
                       f"{f['verdict']}")
        if self.visible:
            v = self.visible
            out.append(f"visible: face {v['face']}, bary {_fmt(v['bary'])}, depth "
                       f"{v['depth']:.9f}, {'front' if v['front'] else 'back'}-facing")
            out.append(f"  position {_fmt(v['position'])}  normal {_fmt(v['normal'])}")
        if self.note:
            out.append(self.note)
        for s in self.sites:
            out.append(f"site {s['site']}: P {_fmt(s['P'])}  n {_fmt(s['n'])}  v {_fmt(s['v'])}"
                       + (f"  weight {s['weight']:.4f}" if "weight" in s else ""))
            if "ambient" in s:
                out.append(f"  ambient {_fmt(s['ambient'])}")
            for li in s["lights"]:
                out.append(f"  light {li['light']}: l {_fmt(li['l'])}  h {_fmt(li['h'])}  "
                           f"r {_fmt(li['r'])}  I {_fmt(li['I'])}")
                if "n.l" in li:
                    out.append(f"    n·l {li['n.l']:.5f}  n·h {li['n.h']:.5f}  v·r "
                               f"{li['v.r']:.5f}  -> diffuse {_fmt(li['diffuse'])}  specular "
                               f"{_fmt(li['specular'])}")
            if "shader_rgb" in s:
                out.append(f"  shader output {_fmt(s['shader_rgb'])}")
        for k, t in self.terms.items():
            out.append(f"{k:>12}: {_fmt(t)}")
        if self.color is not None:
            out.append(f"colour {_fmt(self.color)} -> rgb8 {self.rgb8}")
        return "\n".join(out)


def _fmt(v):
    return "(" + ", ".join(f"{c:.4f}" for c in np.asarray(v, dtype=float).ravel()) + ")"


def _list(a):
    return [float(c) for c in np.asarray(a, dtype=float).ravel()]


def _fragments_at(frame, px, py):
    """All raster triangles covering snapped point (px, py): (keys, z, culled) in draw order."""
    vert, proj, raster, fns = frame.vertex_out, frame.projected, frame.depth_out, frame.stage_functions
    tris = [simple_triangles(vert, proj, window_cm(proj), frame.clip_out.simple),
            raster.subs]
    found = []
    for t in tris:
        if len(t) == 0:
            continue
        inbox = ((t.X.min(axis=1) <= px) & (t.X.max(axis=1) >= px)
                 & (t.Y.min(axis=1) <= py) & (t.Y.max(axis=1) >= py))
        t = t.take(np.flatnonzero(inbox))
        keep, degenerate, culled, _, _ = setup_triangles(t, frame.size,
                                                      frame.options["cull_backfaces"])
        t = t.take(np.flatnonzero(~degenerate))
        culled = culled[~degenerate]
        X, Y = counter_clockwise(t)
        inside = np.ones(len(t), dtype=bool)
        for k in range(3):
            ax, ay, bx, by = X[:, k], Y[:, k], X[:, (k + 1) % 3], Y[:, (k + 1) % 3]
            e = np.asarray(fns["edge_function"](ax, ay, bx, by, px, py))
            owned = np.asarray(fns["owns_edge"](bx - ax, by - ay), dtype=bool)
            inside &= (e > 0) | ((e == 0) & owned)
        z0, zx, zy = depth_planes(t)
        z = np.clip(z0 + zx * (px - t.fx[:, 0]) + zy * (py - t.fy[:, 0]), 0, 1)
        found.append((t.key[inside], z[inside], culled[inside]))
    if not found:
        return np.zeros(0, np.int64), np.zeros(0), np.zeros(0, bool)
    keys, z, culled = (np.concatenate(p) for p in zip(*found))
    order = np.argsort(keys, kind="stable")
    return keys[order], z[order], culled[order]


def _site_story(frame, P, n, v, material, lights, Ia, fns):
    """Every vector, dot product and term at one shading site (arrays (1, 3))."""
    spec_name = frame.specular_stage
    site = {"P": _list(P), "n": _list(n), "v": _list(v),
            "ambient": _list(fns["ambient"](material.ka, material.color, Ia)), "lights": []}
    for i, light in enumerate(lights):
        l = np.asarray(fns["light_vector"](P, light), dtype=float)
        I = shade.light_intensity(P, light)
        h, r = shade.half_vector(l, v), shade.reflect(n, l)
        site["lights"].append({
            "light": i, "type": type(light).__name__, "l": _list(l), "h": _list(h),
            "r": _list(r), "I": _list(np.broadcast_to(I, (1, 3))),
            "n.l": float(shade.dot(n, l)[0]), "n.h": float(shade.dot(n, h)[0]),
            "v.r": float(shade.dot(v, r)[0]),
            "diffuse": _list(fns["diffuse"](n, l, material.kd, material.color, I)),
            "specular": _list(fns[spec_name](n, l, v, material.ks, material.specular_color, I,
                                             material.n)),
            "specular_model": spec_name})
    return site


def explain_pixel(frame, x: int, y: int) -> PixelStory:
    W, H = frame.size
    if not (0 <= x < W and 0 <= y < H):
        raise ValueError(f"pixel ({x}, {y}) is outside the {W}x{H} image")
    story = PixelStory(x, y, frame.mode)
    _fragment_history(story, frame, x, y)
    story.color = _list(frame.color[y, x])
    story.rgb8 = [int(c) for c in frame.rgb8()[y, x]]
    g = frame.gbuffer
    pix = y * W + x
    i = int(np.searchsorted(g.pix, pix))
    if i >= len(g.pix) or g.pix[i] != pix:
        story.note = "background colour"
        return story
    face = int(g.face[i])
    story.visible = {"face": face, "mesh": frame.mesh_names[int(frame.vertex_out.mesh_of(face))],
                     "bary": _list(g.bary[i]), "depth": float(g.depth[i]),
                     "front": bool(g.front[i]), "position": _list(g.world(i)),
                     "normal": _list(g.normal[i])}
    terms = frame.pixel_terms
    if "unlit" in terms:
        story.note = f"{frame.mode}: unlit — colour {_fmt(terms['unlit'][i])}, no lighting"
    elif frame.shader_sites:
        _shader_story(story, frame, i)
    else:
        _model_story(story, frame, i, face)
    return story


def _fragment_history(story, frame, x, y) -> None:
    """Every fragment that reached pixel (x, y), in draw order, with its depth-test verdict."""
    W, H = frame.size
    keys, z, culled = _fragments_at(frame, x * SUBPIXEL, (H - 1 - y) * SUBPIXEL)
    z_test = frame.mode != "minimal"
    depth_test = frame.stage_functions["depth_test"]
    current = None
    mesh_of = frame.vertex_out.mesh_of
    winner = int(frame.depth_out.winner[y * W + x])
    for k, zz, c in zip(keys, z, culled):
        face = int(k // MAX_SUB)
        entry = {"face": face, "mesh": frame.mesh_names[int(mesh_of(face))], "depth": float(zz),
                 "sub_triangle": int(k % MAX_SUB)}
        if c:
            entry["verdict"] = "culled (back face): never rasterized"
        elif not z_test:
            entry["verdict"] = "written (no depth test)"
        elif current is None or bool(np.asarray(depth_test(np.array([zz]),
                                                            np.array([current])))[0]):
            entry["verdict"] = ("passed depth test (buffer was empty)" if current is None else
                                f"passed depth test ({zz:.9f} < {current:.9f})")
            current = zz
        else:
            entry["verdict"] = f"failed depth test ({zz:.9f} >= {current:.9f})"
        if int(k) == winner:
            entry["verdict"] += " — VISIBLE"
        story.fragments.append(entry)


def _shader_story(story, frame, i) -> None:
    """The shader's inputs (P, n, v, per light l, h, r, I) and output at the site(s) that made
    the colour of G-buffer pixel ``i``."""
    g = frame.gbuffer
    mesh = int(frame.vertex_out.mesh_of(int(g.face[i])))
    entry = next(e for e in frame.shader_sites if e["mesh"] == mesh)
    grp, s, rgb = entry["group"], entry["sites"], entry["rgb"]
    j = i if isinstance(grp.sel, slice) else int(np.searchsorted(grp.sel, i))
    if s.kind == "pixel":
        ks, weights, what = [j], None, ["this pixel"]
    elif s.kind == "face":
        ks, weights = [int(grp.index[j])], None
        what = [f"face {int(g.face[i])} (one colour for the whole face)"]
    else:
        back = len(grp.P) if grp.two_sided and bool(grp.flip[j]) else 0
        ks, weights = [int(k) + back for k in grp.index[j]], grp.bary[j]
        what = [f"vertex {int(v)} of face {int(g.face[i])}"
                for v in frame.vertex_out.faces[int(g.face[i])]]
    for n, k in enumerate(ks):
        site = {"site": what[n], "P": _list(s.P[k]), "n": _list(s.n[k]), "v": _list(s.v[k]), "lights": [],
                "shader_rgb": _list(rgb[k])}
        if weights is not None:
            site["weight"] = float(weights[n])
        for li, light in enumerate(s.lights):
            I = light.I if np.ndim(light.I) == 1 else light.I[k]
            site["lights"].append({"light": li, "l": _list(light.l[k]), "h": _list(light.h[k]),
                                   "r": _list(light.r[k]), "I": _list(I)})
        story.sites.append(site)
    story.note = (f"shader {frame.options['shader']} ran per {s.kind}"
                  + ("; the pixel's colour is the vertices' outputs weighted by bary"
                     if s.kind == "vertex" else "")
                  + (" (back face, two-sided: lit with -n)"
                     if frame.options["two_sided"] and not bool(g.front[i]) else ""))
    story.terms["shader"] = _list(frame.pixel_terms["shader"][i])


def _model_story(story, frame, i, face) -> None:
    """Every vector and term of the built-in model at the shading site(s) of pixel ``i``."""
    g, terms = frame.gbuffer, frame.pixel_terms
    lights, materials, Ia = frame.scene_state
    mat = materials[int(frame.vertex_out.mesh_of(face))]
    vert, fns, opt = frame.vertex_out, frame.stage_functions, frame.options
    flip = opt["two_sided"] and not bool(g.front[i])
    sign = -1.0 if flip else 1.0
    ortho = frame.camera.projection == "orthographic" and not opt["local_viewer"]
    forward = np.subtract(frame.camera.target, frame.camera.eye)
    forward = forward / np.linalg.norm(forward) if ortho else None

    def view(P):
        return shade.view_vector(P, frame.camera.eye, forward)

    if frame.mode == "phong" or (frame.mode == "flat" and opt["flat_per_pixel"]):
        P = g.world(i)[None]
        n = (g.normal[i] if frame.mode == "phong" else vert.face_normals([face])[0])[None] * sign
        site = _site_story(frame, P, n, view(P), mat, lights, Ia, fns)
        site["site"] = "this pixel" + (" (face normal)" if frame.mode == "flat" else "")
        story.sites.append(site)
    elif frame.mode == "flat":
        P = vert.world[vert.faces[face]].mean(axis=0)[None]
        n = vert.face_normals([face]) * sign
        site = _site_story(frame, P, n, view(P), mat, lights, Ia, fns)
        site["site"] = f"centroid of face {face} (one colour for the whole face)"
        story.sites.append(site)
    else:
        for k, vid in enumerate(vert.faces[face]):
            P = vert.world[vid][None]
            n = vert.normal[vid][None] * sign
            site = _site_story(frame, P, n, view(P), mat, lights, Ia, fns)
            site["site"] = f"vertex {int(vid)} of face {face}"
            site["weight"] = float(g.bary[i, k])
            story.sites.append(site)
        story.note = "gouraud: the pixel's terms are the vertices' terms weighted by bary"
    if flip:
        story.note += " (back face, two-sided: lit with -n)"
    story.terms["ambient"] = _list(terms["ambient"][i])
    for key in ("diffuse", "specular"):
        for li, t in enumerate(terms[key]):
            story.terms[f"{key}[{li}]"] = [0.0, 0.0, 0.0] if t is None else _list(t[i])
