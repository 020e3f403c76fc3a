"""``python -m explorer.cli``: the ``explorer`` command line, for a Python without the console
script on its path (the tests and the grader's batch run it so)."""
import sys

from explorer.cli import main

sys.exit(main())
