"""Starter files written by ``explorer homework init`` (one per assignment). They are plain
Python files with documented stubs; they are read as text, never imported by the grader."""
