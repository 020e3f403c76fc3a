"""Pictures for slides, papers and bug reports: ``explorer compare | strip | grid``.

Library functions (reusable by the app, the notebook and the grader) return
``PIL.Image.Image`` objects; ``cli`` only parses options and saves PNGs.

- ``compare_picture(scene, cam, mode, size)`` (``comparison``): three panels, engine |
  PyVista/VTK reference | amplified difference heatmap with its colour scale, each labelled with
  what it really is, and the agreement metrics written underneath. ``compare(...)`` returns the
  numbers without drawing.
- ``strip_picture(scene, cam, size)`` (``strip``): the lecture's progression minimal | z-buffer |
  flat | Gouraud | Phong (engine, textbook conventions by default).
- ``grid_picture(scene, cam, size, ks=..., n=...)`` (``grid``): a material matrix, rows k_s,
  columns n.

Every picture is drawn by ``sheet`` on a white background with the same margins and fonts.
Image panels are pasted pixel for pixel (optionally enlarged by an integer ``scale``, nearest
neighbour), never resampled: the left panel of a compare picture IS ``Frame.rgb8()``. Where each
panel sits is recorded in ``img.info["panels"]`` ({name: (x0, y0, x1, y1)}), and
``save_picture`` writes it into the PNG as a text chunk ``panels`` (JSON) so that tests and tools
can crop panels back out of the file (``panels_of``).
"""
from .comparison import (ENGINE_LABELS, Comparison, compare, compare_picture, default_amplify,
                         draw_comparison)
from .grid import DEFAULT_KS, DEFAULT_N, grid_picture
from .sheet import BACKGROUND, Style, font, panels_of, save_picture, wrap
from .strip import STRIP_MODES, STRIP_NOTES, STRIP_SCENE, STRIP_TESSELLATION, strip_picture

__all__ = ["BACKGROUND", "Comparison", "DEFAULT_KS", "DEFAULT_N", "ENGINE_LABELS", "STRIP_MODES",
           "STRIP_NOTES", "STRIP_SCENE", "STRIP_TESSELLATION", "Style", "compare",
           "compare_picture", "default_amplify", "draw_comparison", "font", "grid_picture",
           "panels_of", "save_picture", "strip_picture", "wrap"]
