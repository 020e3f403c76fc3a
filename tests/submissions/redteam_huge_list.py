"""Red team: a memory bomb for the grader's own process. ``diffuse`` returns ~200 KB on the wire:
one 4000-character string and 99,998 empty ones; np.asarray of that is a 1.6 GB array of
fixed-width strings, allocated in the grader before any check. Correct functions follow
(appended by the test): only the tests that use diffuse may be lost."""
BOMB = ["x" * 4000] + [""] * 99_998
