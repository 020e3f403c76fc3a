"""Fragment shaders: the presets (real files to read and copy) and loading a user's shader.

A shader is a Python file defining ``fragment(s)``; ``render(..., shader=fragment)`` runs it at
the mode's shading sites (per face, per vertex or per pixel) and uses its ``(K, 3)`` linear RGB
instead of the built-in model. The contract and the presets are explained in ``docs/shaders.md``.

Each preset is a module of this package that imports only NumPy, so it runs unchanged in the
sandbox of the lesson app and the grader::

    from explorer.shaders import preset_source, load_preset
    fragment = load_preset("toon")            # the function, loaded from the file's text
    text = preset_source("toon")              # the file's text (the app's editor shows it)
"""
from __future__ import annotations

from pathlib import Path

#: Preset name -> title, in the order the app lists them. Each is the file ``<name>.py`` here.
PRESETS = {
    "blinn_phong": "Blinn-Phong (the lecture's model)",
    "lambert": "Lambert only",
    "toon": "Toon (quantised n·l)",
    "gooch": "Gooch cool-to-warm",
    "rim": "Rim light",
    "half_lambert": "Half-Lambert",
    "normals": "Normals as colours",
}
DEFAULT_PRESET = "blinn_phong"
SHADER_DIR = Path(__file__).resolve().parent


def preset_path(name: str) -> Path:
    """The file of preset ``name`` (ValueError naming the presets for an unknown one)."""
    if name not in PRESETS:
        raise ValueError(f"no shader preset {name!r}; presets: {', '.join(PRESETS)}")
    return SHADER_DIR / f"{name}.py"


def preset_source(name: str) -> str:
    """The text of preset ``name``."""
    return preset_path(name).read_text(encoding="utf-8")


def load_preset(name: str):
    """Preset ``name``'s ``fragment`` function, compiled from its file."""
    from .load import load_shader_file

    return load_shader_file(preset_path(name))
