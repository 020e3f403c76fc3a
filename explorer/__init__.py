"""Everything around the engine (``pipeline``), one package per part:

- ``reference``: the PyVista/VTK reference render matched to the engine (``reference_render``),
  the engine-against-reference agreement over the catalog, and the true sphere ray-cast as an
  independent ground truth (``analytic``);
- ``pictures``: comparison pictures for slides (compare, strip, grid);
- ``app``: the lesson app (Panel); ``notebook``: its parts in Jupyter;
- ``grader``: the homework autograder; ``sandbox``: the wall around untrusted code;
- ``shaders``: programmable shading's presets and the loading of a user's shader;
- ``bench``: every benchmark;
- ``cli``: the ``explorer`` command line (each part adds its subcommands).

Shared by the parts: ``scenes`` (the scene catalog), ``metrics`` (image comparison) and
``visualize`` (any buffer as a picture, saved as PNG). Dependencies point one way: ``explorer``
uses ``pipeline``, never the reverse.
"""
