"""The page's address as a description of its state: ``?lesson=08-phong-specular&ks=0.8&n=64``.

A lecturer copies the address bar and hands the link out: opening it gives the same lesson with
the same controls. Only the settings that differ from the lesson's own are written, so a link
stays short and readable. Plain Python (no Panel): ``query_from_state`` and ``apply_query`` are
inverse to each other on everything the page's controls can change.

Keys (all optional except ``lesson``):

=========== ========================================================================
lesson      lesson name (file stem)
scene       catalog name, ``mesh:<file>``
tess        tessellation of the catalog's parametric meshes (sphere, icosphere, torus)
mode        minimal | zbuffer | flat | gouraud | phong
specular    blinn | phong
unlit       material | face
ka kd ks n  material coefficients (numbers)
color       material colour C_d, ``r,g,b`` linear floats in [0, 1]
ambient     I_a, one grey level or ``r,g,b``
lights      ``;``-separated lights, each ``dir:dx,dy,dz:r,g,b:intensity[:off]`` or
            ``point:x,y,z:r,g,b:intensity[:off]`` (direction of travel / world position)
az el dist  camera orbit: azimuth and elevation (degrees), distance
fov         vertical field of view (degrees)
size        image side in pixels
buffer      the buffer shown beside the final image
=========== ========================================================================
"""
from __future__ import annotations

import math
from dataclasses import replace

from pipeline import MODES

#: Keys in the order they are written.
KEYS = ("lesson", "scene", "tess", "mode", "specular", "unlit", "ka", "kd", "ks", "n", "color",
        "ambient", "lights", "az", "el", "dist", "fov", "size", "buffer")
SIZE_LIMITS = (16, 1024)
TESS_LIMITS = (1, 128)


def num(v: float) -> str:
    """A float as short text that reads back to the same float (``0.85``, ``32``)."""
    v = float(v)
    for digits in (6, 10, 17):
        s = format(v, f".{digits}g")
        if float(s) == v:
            return s
    return repr(v)


def vec(v) -> str:
    return ",".join(num(c) for c in v)


def lights_text(lights) -> str:
    parts = []
    for li in lights:
        kind = "point" if li.type == "point" else "dir"
        parts.append(f"{kind}:{vec(li.vector)}:{vec(li.color)}:{num(li.intensity)}"
                     + ("" if li.on else ":off"))
    return ";".join(parts)


def query_from_state(lesson_name: str, state, default, buffer: str | None = None,
                     default_buffer: str | None = None) -> dict:
    """The query parameters (str -> str) of ``state`` (a LessonState) against ``default`` (the
    lesson's own LessonState): ``lesson`` plus every key whose value differs."""
    q = {"lesson": lesson_name}

    def put(key, value, base):
        if value != base:
            q[key] = value

    put("scene", state.scene_name, default.scene_name)
    if state.tessellation != default.tessellation and state.tessellation is not None:
        q["tess"] = str(int(state.tessellation))
    put("mode", state.mode, default.mode)
    put("specular", state.specular, default.specular)
    put("unlit", state.unlit, default.unlit)
    m, d = state.material, default.material
    for key in ("ka", "kd", "ks", "n"):
        put(key, num(getattr(m, key)), num(getattr(d, key)))
    put("color", vec(m.color), vec(d.color))
    a = tuple(float(c) for c in state.ambient)
    a_text = num(a[0]) if a[0] == a[1] == a[2] else vec(a)
    da = tuple(float(c) for c in default.ambient)
    put("ambient", a_text, num(da[0]) if da[0] == da[1] == da[2] else vec(da))
    put("lights", lights_text(state.lights), lights_text(default.lights))
    put("az", num(state.azimuth), num(default.azimuth))
    put("el", num(state.elevation), num(default.elevation))
    put("dist", num(state.distance), num(default.distance))
    put("fov", num(state.fov), num(default.fov))
    put("size", str(int(state.size)), str(int(default.size)))
    if buffer is not None and buffer != default_buffer:
        q["buffer"] = buffer
    return q


def _float(text, key, lo=-math.inf, hi=math.inf):
    try:
        v = float(text)
    except (TypeError, ValueError):
        raise ValueError(f"{key}={text!r} is not a number") from None
    if not math.isfinite(v) or not lo <= v <= hi:
        raise ValueError(f"{key}={text!r} must be a number in [{lo:g}, {hi:g}]")
    return v


def _vec(text, key, lo=-math.inf, hi=math.inf):
    parts = [p for p in str(text).split(",") if p.strip()]
    if len(parts) != 3:
        raise ValueError(f"{key}={text!r}: give three numbers separated by commas")
    return tuple(_float(p, key, lo, hi) for p in parts)


def parse_lights(text: str):
    """``lights=`` text -> list of LightSpec (ValueError with a clear message)."""
    from .state import LightSpec

    out = []
    for item in [p for p in str(text).split(";") if p.strip()]:
        f = item.split(":")
        if len(f) not in (4, 5) or f[0] not in ("dir", "point") or (len(f) == 5 and f[4] != "off"):
            raise ValueError(f"lights: {item!r} is not kind:x,y,z:r,g,b:intensity[:off] "
                             f"(kind dir or point)")
        spec = LightSpec("point" if f[0] == "point" else "directional", _vec(f[1], "lights"),
                         _vec(f[2], "lights", 0, 100), _float(f[3], "lights", 0, 100),
                         len(f) == 4)
        spec.light()  # validates (zero direction)
        out.append(spec)
    if len(out) > 8:
        raise ValueError("lights: at most 8 lights")
    return out


def apply_query(state, query: dict) -> tuple[str | None, list[str]]:
    """Apply the control keys of ``query`` (str -> str) to ``state`` in place.

    Returns (buffer or None, problems): a key with a bad value is skipped and named in
    ``problems`` (one line each), the others still apply."""
    from explorer.scenes import SCENES

    problems = []
    buffer = None
    for key in KEYS[1:]:
        if key not in query:
            continue
        raw = query[key]
        try:
            if key == "scene":
                if raw not in SCENES and not raw.startswith("mesh:"):
                    raise ValueError(f"scene={raw!r} is not a catalog scene or mesh:<file>")
                old = (state.scene_name, state.tessellation)
                if raw != old[0]:  # a lesson's tessellation belongs to the lesson's scene
                    state.scene_name, state.tessellation = raw, None
                    try:
                        state.scene
                    except ValueError:
                        state.scene_name, state.tessellation = old
                        raise ValueError(f"scene={raw!r} cannot be loaded") from None
            elif key == "tess":
                state.tessellation = int(_float(raw, key, *TESS_LIMITS))
            elif key == "mode":
                if raw not in MODES:
                    raise ValueError(f"mode={raw!r}: one of {', '.join(MODES)}")
                state.mode = raw
            elif key in ("specular", "unlit"):
                options = ("blinn", "phong") if key == "specular" else ("material", "face")
                if raw not in options:
                    raise ValueError(f"{key}={raw!r}: one of {', '.join(options)}")
                setattr(state, key, raw)
            elif key in ("ka", "kd", "ks"):
                state.material = replace(state.material, **{key: _float(raw, key, 0, 10)})
            elif key == "n":
                state.material = replace(state.material, n=_float(raw, key, 0, 10000))
            elif key == "color":
                state.material = replace(state.material, color=_vec(raw, key, 0, 1))
            elif key == "ambient":
                state.ambient = (_vec(raw, key, 0, 10) if "," in raw
                                 else (_float(raw, key, 0, 10),) * 3)
            elif key == "lights":
                state.lights = parse_lights(raw)
            elif key == "az":
                state.azimuth = _float(raw, key, -180, 180)
            elif key == "el":
                state.elevation = _float(raw, key, -89, 89)
            elif key == "dist":
                state.distance = _float(raw, key, 0.5, 100)
            elif key == "fov":
                state.fov = _float(raw, key, 1, 170)
            elif key == "size":
                state.size = int(_float(raw, key, *SIZE_LIMITS))
            elif key == "buffer":
                buffer = str(raw)
        except ValueError as exc:
            problems.append(str(exc))
    return buffer, problems
