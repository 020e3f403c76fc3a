"""The homework autograder (issue 5).

- ``assignments``: the assignments (``shading``, ``raster``): stage functions and test scenes.
- ``sandbox`` + ``worker``: the student's functions run only in a child process with memory,
  CPU and wall-time limits; results come back as plain arrays (``protocol``, no pickle).
- ``grade``: expected renders (engine stages, in the grader's process, after the child's renders),
  buffer-by-buffer checks in pipeline order, symptoms, known-mistake diagnosis (``mistakes``),
  the worst pixel's story, Gradescope's results.json and PNG artifacts (``images``).
- ``batch``: a folder of submissions in parallel; ``cli``: ``explorer homework init``,
  ``explorer grade``, ``explorer grade-batch``. Docs: docs/grading.md.
"""
from .assignments import ASSIGNMENTS
from .grade import grade
from .sandbox import Limits

__all__ = ["ASSIGNMENTS", "grade", "Limits"]
