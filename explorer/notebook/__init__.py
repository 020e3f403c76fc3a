"""The explorer in Jupyter (JupyterLab, Notebook 7, VS Code): what the app shows, a notebook
shows. Docs: ``docs/notebook.md``; examples: ``examples/*.ipynb``.

From the engine alone (``pipeline``), a ``Frame`` displays as its final image, and
``frame.show("depth")`` is any buffer drawn as the app draws it (colour map, range, caption);
``frame.explain(x, y)`` prints a pixel's story; a ``Scene`` or ``Mesh`` describes itself.

This package adds::

    from explorer.notebook import lesson, compare, strip, grid, lobe, story, row, build_scene

    scene, cam = build_scene("sphere")      # the catalog (explorer.scenes), or your own Scene
    compare(scene, cam, mode="phong")       # engine | PyVista reference | difference, metrics
    strip("torus")                          # minimal | z-buffer | flat | Gouraud | Phong
    grid("sphere", ks=[0.2, 0.8], n=[8, 64])   # the k_s x n material matrix
    lobe(n=64)                              # the cos^n lobe
    story(frame, 200, 150)                  # the pixel inspector's tables
    row(frame, frame.show("depth"), frame.show("specular"))   # pictures side by side
    lesson("08-phong-specular", ks=0.8)     # the lesson's page, live in the notebook

Figures are ``explorer.pictures``'s (the CLI's), the page is ``explorer.app``'s ``LessonApp``;
nothing is drawn a second time. Everything comes from the installed packages: no CDN.
"""
from explorer.scenes import SCENES, build_scene

from .figures import Figure, Story, compare, grid, lobe, row, story, strip
from .offline import extension
from .page import LessonPage, lesson, lesson_names

__all__ = ["lesson", "lesson_names", "extension", "LessonPage", "compare", "strip", "grid",
           "lobe", "story", "row", "Figure", "Story", "build_scene", "SCENES"]
