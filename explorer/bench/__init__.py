"""Every benchmark of the explorer: commands anyone can rerun, whose reports go to
docs/benchmarks/ (figures are medians and same-run ratios; the machine is shared).

``explorer bench`` (``cli``, run by ``run``): the engine's time against its error and what each
skip is worth, one module per part — ``sweep`` (against the analytic truth), ``headline``,
``scaling``, ``skips``, ``depth``, ``backends`` (NumPy and compiled side by side) — on the
benchmark's scene (``scene``: the UV sphere and PyVista's steady-state frame of it), reported by
``report`` (Markdown) and ``plots`` (PNG).

The lesson app, each ``python -m explorer.bench.<name>``:

- ``app_latency``: a slider move to the new image, in Chromium and in the engine alone;
- ``shader_latency``: the same for lesson 14's shader editor;
- ``classroom``: a class at once, K sessions against one ``explorer serve`` (``session``: the
  server and the light client; ``browser``: the one real Chromium; ``press``: where one press's
  server CPU goes, ``--profile``; ``memory``: the memory per session, ``--memory``).

``timing`` (medians, interleaving, the progress bar) and ``procstat`` (a process tree's memory
and CPU from /proc) serve them all. The sandbox's and the grader's own benchmarks live with
their parts (``explorer.sandbox.bench``, ``explorer.grader.benchmark``).
"""
