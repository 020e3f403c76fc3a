"""Everything around the engine: the PyVista reference, comparison metrics, autograder, app."""
