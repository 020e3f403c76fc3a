"""Speed-only implementations of pipeline stages.

Every function here stands for a function of the core stage modules (``pipeline/*.py``): the
same inputs, the same outputs, bit for bit (``tests/test_fast.py`` checks each pair). Nothing
here is needed to understand the pipeline; read the core module first. The core never imports
this package: only the dispatcher in ``pipeline/engine.py`` chooses between the two.

- ``spans``: the span rasterizer (exact x-intervals per row) for ``rasterize.rasterize_bbox``.
- ``zbuffer``: packed depth keys, ``ufunc.at`` resolve and hierarchical z for
  ``depth.resolve_in_order``; ``raster``: both driven in batches (rasterize + depth together).
- ``interpolate``: component-major, shading-precision interpolation for
  ``interpolate.run_interpolate``.
- ``lighting``: per-light factors precomputed once (``light_factors``), and the material applied
  to them (``combine``), for ``shade.shade_points``.
"""
