import os
import sys

# tests import their helpers (slow_reference, vtk_model, ...) as top-level modules
sys.path.insert(0, os.path.dirname(__file__))

import pytest  # noqa: E402


# One lesson-app server and one Chromium per test process, shared by every browser test module
# (Playwright's sync API allows one running instance per thread).
@pytest.fixture(scope="session")
def app_server():
    from browser_harness import served_app

    with served_app() as url:
        yield url


@pytest.fixture(scope="session")
def chromium():
    from browser_harness import launched_chromium

    with launched_chromium() as browser:
        yield browser
