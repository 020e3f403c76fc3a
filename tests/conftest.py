import os
import sys

# tests import their helpers (slow_reference, vtk_model, ...) as top-level modules
sys.path.insert(0, os.path.dirname(__file__))
