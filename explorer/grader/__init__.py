"""The homework autograder (issue 5).

- ``assignments``: the assignments (``shading``, ``raster``): stage functions and test scenes.
- ``sandbox``: the engine runs in the grader; the student's functions are proxies to their
  module in a hardened child (``explorer.sandbox``): no project imports or files, limits, its
  own uid when root, plain values only (no pickle), the process tree checked gone.
- ``grade``: expected renders (engine stages, in the grader's process, after the child's renders),
  buffer-by-buffer checks in pipeline order, symptoms, known-mistake diagnosis (``mistakes``),
  the worst pixel's story from the student's own buffers (``story``), the integrity verdict,
  Gradescope's results.json (bounded, student text escaped: ``text``) and PNG artifacts
  (``images``).
- ``batch``: a folder of submissions in parallel; ``cli``: ``explorer homework init``,
  ``explorer grade``, ``explorer grade-batch``. Docs: docs/grading.md.
"""
from .assignments import ASSIGNMENTS
from .grade import grade
from .sandbox import Limits

__all__ = ["ASSIGNMENTS", "grade", "Limits"]
