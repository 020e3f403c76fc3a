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


def pytest_sessionstart(session):
    """The engine's compiled kernels, compiled (or loaded from their disk cache) once before any
    test renders: in the xdist controller first (it runs before the workers start, so a cold
    cache is compiled once, not by every worker at the same time), then each worker loads them."""
    from pipeline.engine import warm_up

    warm_up()
