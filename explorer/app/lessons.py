"""Lesson files: Markdown text with a TOML front matter, loaded and validated here.

A lesson is DATA (no Python): ``lessons/NN-name.md``::

    +++
    title = "Lambert's cosine law"
    scene = "cube-60"            # catalog name (explorer.scenes.SCENES) or "mesh:<file>" from meshes/
    mode = "flat"                # minimal | zbuffer | flat | gouraud | phong
    specular = "blinn"           # blinn | phong
    size = 384                   # square image side in pixels (64..1024)
    eye = [0, 0, 3.5]            # camera position, world space (looks at the origin)
    fov = 30.0                   # vertical, degrees
    buffers = ["color", "diffuse"]   # buffers offered first in the buffer view
    ambient = 1.0                # I_a, a grey level or [r, g, b]
    unlit = "material"           # material | face: colour of the unlit modes
    lobe = true                  # show the cos^n lobe plot
    reference = false            # open the PyVista reference pane
    panel = "shader"             # the lesson's own panel (views.EXTRA_PANELS)
    core = true                  # on the 50-minute lab path (else optional)
    minutes = 6                  # how long it takes in a lab (the picker shows it)
    prompts = ["Try this ..."]

    [material]                   # any of color, ka, kd, ks, n, specular_color
    ks = 0.0

    [[lights]]                   # none: the scene's own lights
    type = "directional"         # directional | point
    direction = [0, 0, -1]       # the way the light TRAVELS (directional)
    # position = [x, y, z]       # world space (point)
    color = [1, 1, 1]
    intensity = 1.0
    on = true

    [[checks]]
    question = "What fraction ...?"
    expected = 0.5               # what the author believes; the tests verify the engine agrees
    tolerance = 0.01             # absolute tolerance for the student's answer
    [checks.answer]              # how the ANSWER is computed from the engine (see ``Probe``)
    ratio = [ {value = "diffuse", faces = [8, 9]}, {value = "diffuse", faces = [8, 9], scene = "cube"} ]
    +++
    # Markdown text of the lesson ...

A check's answer is a probe or a ratio of two probes. A probe renders the lesson's setup (with
any of ``scene``, ``mode``, ``specular``, ``eye``, ``size``, ``material``, ``lights``, ``ambient``
overridden, and ``shader = "<preset>"`` to render with one of ``explorer.shaders``' presets)
and reads one number from the Frame (see ``PROBE_VALUES``) — or evaluates the engine's own
``shade.power`` for a lobe value (``value = "lobe"``, ``angle`` degrees, ``n``; ``value =
"half_width"``: the angle in degrees where cos^n falls to one half).

Every error raises ``LessonError`` naming the file and the problem; the app shows it as a message.
"""
from __future__ import annotations

import os
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from pipeline import MODES

PROJECT_ROOT = Path(__file__).resolve().parents[2]
#: The only folders the app reads lessons and mesh files from ($EXPLORER_LESSON_DIR and
#: $EXPLORER_MESH_DIR override them, e.g. for a non-editable install).
LESSON_DIR = Path(os.environ.get("EXPLORER_LESSON_DIR") or PROJECT_ROOT / "lessons")
MESH_DIR = Path(os.environ.get("EXPLORER_MESH_DIR") or PROJECT_ROOT / "meshes")
MESH_SUFFIXES = (".ply", ".obj", ".stl", ".off", ".glb", ".gltf")

_SAFE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,80}$")

#: Values a probe can read. Image values take ``pixel = [x, y]`` (column, row from the top) or
#: ``faces = [ids]`` (mean over the pixels where one of those faces is visible) or neither (mean
#: over all covered pixels); RGB values take ``channel`` (0..2, default 0).
PROBE_VALUES = {
    "ambient": "term", "diffuse": "term", "specular": "term",        # + "diffuse[i]" etc.
    "color": "image", "depth": "image", "face": "image", "coverage": "image",
    "max_coverage": "scalar", "visible_pixels": "scalar", "shading_sites": "scalar",
    "fragments": "story", "n.l": "story", "n.h": "story", "v.r": "story", "n.r": "story",
    "lobe": "lobe", "half_width": "lobe",
}
_SETUP_KEYS = ("scene", "mode", "specular", "eye", "fov", "size", "material", "lights",
               "ambient", "unlit", "tessellation")
_MATERIAL_KEYS = ("color", "ka", "kd", "ks", "n", "specular_color")
_LIGHT_KEYS = ("type", "direction", "position", "color", "intensity", "on")
_TOP_KEYS = _SETUP_KEYS + ("title", "buffers", "lobe", "reference", "prompts", "checks", "order",
                           "panel", "core", "minutes")


class LessonError(ValueError):
    """A lesson file that cannot be used; the message names the file and the problem."""


@dataclass
class Check:
    """One check question. ``answer`` is the probe spec (dict), ``expected`` the author's value,
    ``tolerance`` the absolute tolerance, ``unit`` shown after the input."""

    question: str
    answer: dict
    expected: float | None = None
    tolerance: float = 0.01
    unit: str = ""
    hint: str = ""


@dataclass
class Lesson:
    """A parsed lesson. ``setup`` holds the scene keys (see the module docstring) with defaults
    filled in; ``text`` is the Markdown body."""

    name: str
    title: str
    text: str
    setup: dict
    buffers: list = field(default_factory=lambda: ["color"])
    prompts: list = field(default_factory=list)
    checks: list = field(default_factory=list)
    lobe: bool = False
    reference: bool = False
    order: int = 0
    panel: str = ""
    core: bool = False
    minutes: int = 5


def safe_name(name: str, what: str) -> str:
    """``name`` if it is a plain file name (letters, digits, ``_ . -``; no path separator, no
    leading dot), else LessonError: nothing a user types may reach outside our folders."""
    if not isinstance(name, str) or not _SAFE_NAME.match(name) or ".." in name:
        raise LessonError(f"{what} {name!r} is not a valid name (use letters, digits, '_', '-', "
                          f"'.'; no folders)")
    return name


def _inside(folder: Path, name: str, what: str) -> Path:
    path = (folder / safe_name(name, what)).resolve()
    if path.parent != folder.resolve():
        raise LessonError(f"{what} {name!r} is outside {folder.name}/")
    return path


def mesh_path(name: str) -> Path:
    """Path of a mesh file in the project's ``meshes/`` folder (name sanitised)."""
    path = _inside(MESH_DIR, name, "mesh file")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise LessonError(f"mesh file {name!r}: use one of {', '.join(MESH_SUFFIXES)}")
    if not path.is_file():
        raise LessonError(f"mesh file {name!r} not found in meshes/")
    return path


def mesh_files() -> list[str]:
    """Names of the mesh files in ``meshes/`` (sorted)."""
    if not MESH_DIR.is_dir():
        return []
    return sorted(p.name for p in MESH_DIR.iterdir()
                  if p.is_file() and p.suffix.lower() in MESH_SUFFIXES and _SAFE_NAME.match(p.name))


def lesson_names(folder: Path | None = None) -> list[str]:
    """Lesson names (file stems) in ``lessons/``, sorted by file name."""
    folder = folder or LESSON_DIR
    return sorted(p.stem for p in folder.glob("*.md") if _SAFE_NAME.match(p.name))


def load_lesson(name: str, folder: Path | None = None) -> Lesson:
    """The lesson ``lessons/<name>.md`` parsed and validated (LessonError otherwise)."""
    folder = folder or LESSON_DIR
    path = _inside(folder, f"{name}.md" if not name.endswith(".md") else name, "lesson")
    if not path.is_file():
        raise LessonError(f"lesson {name!r} not found (lessons: {', '.join(lesson_names(folder))})")
    try:
        source = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise LessonError(f"lesson {path.name}: cannot read it: {exc}") from None
    return parse_lesson(source, path.stem)


def parse_lesson(source: str, name: str = "lesson") -> Lesson:
    """Parse the text of a lesson file (front matter between ``+++`` lines, then Markdown)."""
    where = f"lesson {name}.md"
    lines = source.splitlines()
    if not lines or lines[0].strip() != "+++":
        raise LessonError(f"{where}: the file must start with a '+++' line opening the TOML "
                          f"front matter")
    try:
        end = next(i for i in range(1, len(lines)) if lines[i].strip() == "+++")
    except StopIteration:
        raise LessonError(f"{where}: the front matter is not closed by a second '+++' line") from None
    try:
        meta = tomllib.loads("\n".join(lines[1:end]))
    except tomllib.TOMLDecodeError as exc:
        raise LessonError(f"{where}: front matter is not valid TOML: {exc}") from None
    text = "\n".join(lines[end + 1:]).strip()
    return _validate(meta, text, name, where)


# -- validation -------------------------------------------------------------------------------
def _num(v, what, lo=None, hi=None):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise LessonError(f"{what} must be a number, got {v!r}")
    v = float(v)
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise LessonError(f"{what} must be in [{lo}, {hi}], got {v}")
    return v


def _vec(v, what):
    if not isinstance(v, list) or len(v) != 3:
        raise LessonError(f"{what} must be a list of 3 numbers, got {v!r}")
    return [_num(c, f"{what}[{i}]") for i, c in enumerate(v)]


def _choice(v, options, what):
    if v not in options:
        raise LessonError(f"{what} must be one of {', '.join(map(str, options))}, got {v!r}")
    return v


def validate_setup(s: dict, where: str, partial: bool = False) -> dict:
    """Check the scene keys of a lesson (or, ``partial``, of a probe's overrides)."""
    from explorer.scenes import SCENES

    out = {}
    for key, v in s.items():
        w = f"{where}: {key}"
        if key == "scene":
            if not isinstance(v, str):
                raise LessonError(f"{w} must be a string")
            if v.startswith("mesh:"):
                mesh_path(v[5:])
            elif v not in SCENES:
                raise LessonError(f"{w} must be one of {', '.join(SCENES)} or 'mesh:<file in "
                                  f"meshes/>', got {v!r}")
        elif key == "mode":
            _choice(v, MODES, w)
        elif key == "specular":
            _choice(v, ("blinn", "phong"), w)
        elif key == "unlit":
            _choice(v, ("material", "face"), w)
        elif key == "eye":
            v = _vec(v, w)
        elif key == "fov":
            v = _num(v, w, 1, 170)
        elif key == "size":
            v = int(_num(v, w, 16, 1024))
        elif key == "tessellation":
            v = int(_num(v, w, 1, 128))
        elif key == "ambient":
            v = [_num(v, w, 0, 10)] * 3 if not isinstance(v, list) else _vec(v, w)
        elif key == "material":
            if not isinstance(v, dict):
                raise LessonError(f"{w} must be a table")
            for k, x in v.items():
                _choice(k, _MATERIAL_KEYS, f"{w} key")
                v[k] = _vec(x, f"{w}.{k}") if k in ("color", "specular_color") else \
                    _num(x, f"{w}.{k}", 0, 10000)
        elif key == "lights":
            if not isinstance(v, list):
                raise LessonError(f"{w} must be an array of tables ([[lights]])")
            v = [_light(li, f"{w}[{i}]") for i, li in enumerate(v)]
        else:
            raise LessonError(f"{where}: unknown key {key!r}")
        out[key] = v
    if not partial:
        out.setdefault("scene", "sphere")
        out.setdefault("mode", "phong")
        out.setdefault("specular", "blinn")
        out.setdefault("size", 384)
        out.setdefault("fov", 30.0)
        out.setdefault("unlit", "material")
        out.setdefault("ambient", [1.0, 1.0, 1.0])
        out.setdefault("material", {})
    return out


def _light(li, w):
    if not isinstance(li, dict):
        raise LessonError(f"{w} must be a table")
    for k in li:
        _choice(k, _LIGHT_KEYS, f"{w} key")
    kind = _choice(li.get("type", "directional"), ("directional", "point"), f"{w}.type")
    out = {"type": kind, "color": _vec(li.get("color", [1, 1, 1]), f"{w}.color"),
           "intensity": _num(li.get("intensity", 1.0), f"{w}.intensity", 0, 100),
           "on": bool(li.get("on", True))}
    if kind == "directional":
        out["direction"] = _vec(li.get("direction", [0, 0, -1]), f"{w}.direction")
        if not any(out["direction"]):
            raise LessonError(f"{w}.direction must not be the zero vector")
    else:
        if "position" not in li:
            raise LessonError(f"{w}: a point light needs a position")
        out["position"] = _vec(li["position"], f"{w}.position")
    return out


def _probe(p, w):
    if not isinstance(p, dict):
        raise LessonError(f"{w} must be a table")
    p = dict(p)
    value = p.pop("value", None)
    base = re.sub(r"\[\d+\]$", "", value) if isinstance(value, str) else value
    if base not in PROBE_VALUES:
        raise LessonError(f"{w}.value must be one of {', '.join(PROBE_VALUES)} (terms may "
                          f"take a light index, e.g. 'diffuse[1]'), got {value!r}")
    out = {"value": value}
    if "shader" in p:
        from explorer.shaders import PRESETS

        out["shader"] = _choice(p.pop("shader"), tuple(PRESETS), f"{w}.shader")
    for k in ("pixel", "faces", "channel", "light", "angle", "n"):
        if k in p:
            x = p.pop(k)
            if k == "pixel":
                if not (isinstance(x, list) and len(x) == 2):
                    raise LessonError(f"{w}.pixel must be [x, y]")
                x = [int(_num(c, f"{w}.pixel", 0, 4096)) for c in x]
            elif k == "faces":
                if not (isinstance(x, list) and x):
                    raise LessonError(f"{w}.faces must be a non-empty list of face ids")
                x = [int(_num(c, f"{w}.faces", 0)) for c in x]
            elif k in ("channel", "light"):
                x = int(_num(x, f"{w}.{k}", 0, 64))
            else:
                x = _num(x, f"{w}.{k}", 0, 10000)
            out[k] = x
    if PROBE_VALUES[base] == "story" and "pixel" not in out:
        raise LessonError(f"{w}: value {value!r} needs pixel = [x, y]")
    if base == "half_width" and "n" not in out:
        raise LessonError(f"{w}: value 'half_width' needs n")
    if base == "lobe" and not ("angle" in out):
        raise LessonError(f"{w}: value 'lobe' needs angle (degrees) and optionally n")
    out["setup"] = validate_setup(p, w, partial=True)
    return out


def _validate(meta: dict, text: str, name: str, where: str) -> Lesson:
    for key in meta:
        if key not in _TOP_KEYS:
            raise LessonError(f"{where}: unknown key {key!r} (known: {', '.join(_TOP_KEYS)})")
    title = meta.get("title")
    if not isinstance(title, str) or not title.strip():
        raise LessonError(f"{where}: needs a title = \"...\"")
    setup = validate_setup({k: meta[k] for k in _SETUP_KEYS if k in meta}, where)
    buffers = meta.get("buffers", ["color"])
    if not (isinstance(buffers, list) and all(isinstance(b, str) for b in buffers)):
        raise LessonError(f"{where}: buffers must be a list of buffer names")
    prompts = meta.get("prompts", [])
    if not (isinstance(prompts, list) and all(isinstance(p, str) for p in prompts)):
        raise LessonError(f"{where}: prompts must be a list of strings")
    checks = []
    for i, c in enumerate(meta.get("checks", [])):
        w = f"{where}: checks[{i}]"
        if not isinstance(c, dict) or not isinstance(c.get("question"), str):
            raise LessonError(f"{w} needs a question = \"...\"")
        ans = c.get("answer")
        if not isinstance(ans, dict) or not (("probe" in ans) ^ ("ratio" in ans)):
            raise LessonError(f"{w} needs [checks.answer] with either probe = {{...}} or "
                              f"ratio = [{{...}}, {{...}}]")
        if "probe" in ans:
            spec = {"probe": _probe(ans["probe"], f"{w}.answer.probe")}
        else:
            r = ans["ratio"]
            if not (isinstance(r, list) and len(r) == 2):
                raise LessonError(f"{w}.answer.ratio must be a list of two probes")
            spec = {"ratio": [_probe(p, f"{w}.answer.ratio[{j}]") for j, p in enumerate(r)]}
        checks.append(Check(
            question=c["question"], answer=spec,
            expected=_num(c["expected"], f"{w}.expected") if "expected" in c else None,
            tolerance=_num(c.get("tolerance", 0.01), f"{w}.tolerance", 0),
            unit=str(c.get("unit", "")), hint=str(c.get("hint", ""))))
    return Lesson(name=name, title=title.strip(), text=text, setup=setup, buffers=buffers,
                  prompts=prompts, checks=checks, lobe=bool(meta.get("lobe", False)),
                  reference=bool(meta.get("reference", False)),
                  order=int(meta.get("order", 0)), panel=_panel(meta.get("panel", ""), where),
                  core=_flag(meta.get("core", False), f"{where}: core"),
                  minutes=int(_num(meta.get("minutes", 5), f"{where}: minutes", 1, 60)))


def _flag(v, what):
    if not isinstance(v, bool):
        raise LessonError(f"{what} must be true or false, got {v!r}")
    return v


def _panel(v, where):
    if not isinstance(v, str) or (v and not _SAFE_NAME.match(v)):
        raise LessonError(f"{where}: panel must be the name of an extra panel, got {v!r}")
    return v
