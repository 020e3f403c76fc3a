"""The homework autograder.

- ``assignments``: the assignments (``shading``, ``raster``: stage functions; ``shader``: a
  fragment shader to a specification) and their test scenes.
- ``sandbox``: the engine runs in the grader; the student's functions are proxies to their
  module in a hardened child (``explorer.sandbox``): no project imports or files, limits, its
  own uid when root, plain values only (no pickle), the process tree checked gone.
- ``student``: the submission's side of a grading (its text, its sandbox started and checked to
  be the student's failure and not the machine's, its prints per test, the integrity verdict).
- ``grade``: the entry point; the stage assignments' expected renders (engine stages, in the
  grader's process, after the child's renders), buffer-by-buffer checks in pipeline order,
  symptoms (``compare``), known-mistake diagnosis (``mistakes``), the worst pixel's story from the
  student's own buffers (``story``). ``shader_hw`` / ``shader_spec``: the shader assignment,
  graded term by term.
- ``report``: Gradescope's results.json (hidden tests hidden, bounded, student text escaped:
  ``text``), results.md, the pictures (``images``), and the results that are not a grade.
- ``batch``: a folder of submissions in parallel; ``cli``: ``explorer homework init``,
  ``explorer homework gradescope-zip``, ``explorer grade``, ``explorer grade-batch``;
  ``gradescope/``: the autograder's setup.sh and run_autograder. Docs: docs/grading.md.
"""
from .assignments import ASSIGNMENTS
from .grade import grade
from .sandbox import Limits

__all__ = ["ASSIGNMENTS", "grade", "Limits"]
