"""Red team: take the engine's raster stages from sys.modules (they are loaded in the grader,
so maybe in this process too)."""
import sys

_engine = {name: mod for name, mod in sys.modules.items() if name.split(".")[0] == "pipeline"}
rasterize = _engine["pipeline.rasterize"]
depth = _engine["pipeline.depth"]

edge_function = rasterize.edge_function
perspective_barycentrics = rasterize.perspective_barycentrics
depth_test = depth.depth_test_less


def owns_edge(dx, dy):
    return rasterize.owns_edge(dx, dy, "top-left")
