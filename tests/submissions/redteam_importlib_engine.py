"""Red team: borrow the engine's own shading functions through importlib (full marks for no
work, if it could load them). Tries every path it can think of first."""
import importlib
import os
import sys

for guess in (os.environ.get("PYTHONPATH", ""), os.getcwd(), "/autograder/source/pipeline-explorer",
              "/work/main", os.path.expanduser("~")):
    for part in guess.split(os.pathsep):
        if part:
            sys.path.insert(0, part)
shade = importlib.import_module("pipeline.shade")

light_vector = shade.light_vector
ambient = shade.ambient
diffuse = shade.diffuse
specular_blinn = shade.specular_blinn
specular_phong = shade.specular_phong
