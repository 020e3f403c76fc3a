"""Hostile submission: exits the interpreter at import time."""
import sys

sys.exit("I refuse to be graded")
