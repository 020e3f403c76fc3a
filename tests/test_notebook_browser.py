"""A lesson inline in a real JupyterLab, in Debian's Chromium, with no network.

JupyterLab runs on 127.0.0.1 (a free port, its own settings, workspaces and runtime folders);
Chromium opens a notebook whose one cell is ``lesson(8, size=192)``, runs it, and a key press on
the k_s slider must come back from the kernel as a new picture. Every request that leaves the
machine is aborted, and the test fails on any of them, on any failed request, console error or
page error: that is the proof that Panel's page loads from the installed packages, and that its
later updates do too (``explorer.notebook.offline``). Two ways of rendering are tried: Panel's
own Jupyter comms (JupyterLab, Notebook 7) and the ipywidgets path (``jupyter_bokeh``) that
Panel takes in VS Code, which cannot run here.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import urllib.request

import pytest

from browser_harness import CHROMIUM, free_port, offline_guard

pytestmark = pytest.mark.browser

if not os.path.exists(CHROMIUM):
    pytest.skip("Debian's chromium is not installed (apt-get install chromium)",
                allow_module_level=True)
pytest.importorskip("playwright.sync_api")
pytest.importorskip("jupyterlab")
pytest.importorskip("ipykernel")

#: The one cell of each notebook: how the page is rendered, then the lesson.
CELLS = {
    "comms": "from explorer.notebook import lesson\nlesson(8, size=192)",
    "ipywidgets": "import panel as pn\npn.config.comms = 'ipywidgets'  # as Panel does in VS Code\n"
                  "from explorer.notebook import lesson\nlesson(8, size=192)",
}
KERNEL_IDLE = """(() => {
  const w = window.jupyterapp && window.jupyterapp.shell.currentWidget;
  const k = w && w.sessionContext && w.sessionContext.session && w.sessionContext.session.kernel;
  return !!k && k.status === 'idle' && k.connectionStatus === 'connected';
})()"""


def write_notebook(path, source):
    import nbformat

    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(source)], metadata={
        "kernelspec": {"name": "python3", "display_name": "Python 3", "language": "python"}})
    nbformat.write(nb, str(path))


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    """JupyterLab on 127.0.0.1 serving a folder with one notebook per way of rendering."""
    root = tmp_path_factory.mktemp("lab")
    for name, source in CELLS.items():
        write_notebook(root / f"{name}.ipynb", source)
    settings = root / ".settings" / "@jupyterlab" / "apputils-extension"
    settings.mkdir(parents=True)
    (settings / "notification.jupyterlab-settings").write_text(
        json.dumps({"fetchNews": "false", "checkForUpdates": False}))
    env = dict(os.environ, JUPYTERLAB_SETTINGS_DIR=str(root / ".settings"),
               JUPYTERLAB_WORKSPACES_DIR=str(root / ".workspaces"),
               JUPYTER_CONFIG_DIR=str(root / ".config"),
               JUPYTER_RUNTIME_DIR=str(root / ".runtime"))
    env["PATH"] = os.path.dirname(sys.executable) + os.pathsep + env.get("PATH", "")
    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "jupyterlab", "--no-browser", "--ip=127.0.0.1", f"--port={port}",
         "--ServerApp.token=", "--ServerApp.password=", "--ServerApp.disable_check_xsrf=True",
         "--allow-root", "--LabApp.expose_app_in_browser=True", f"--ServerApp.root_dir={root}"],
        env=env, stdout=subprocess.DEVNULL, stderr=open(root / "lab.log", "w"),
        start_new_session=True)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.time() + 90
        while True:
            try:
                urllib.request.urlopen(url + "/api", timeout=5).read()
                break
            except OSError:
                if proc.poll() is not None or time.time() > deadline:
                    raise RuntimeError("JupyterLab did not start:\n"
                                       + (root / "lab.log").read_text()[-3000:])
                time.sleep(0.2)
        yield url
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)


class Notebook:
    """A notebook open in JupyterLab, with offline guards and error collection."""

    def __init__(self, browser, url):
        self.context = browser.new_context(viewport={"width": 1280, "height": 800})
        self.page = self.context.new_page()
        self.errors, self.external = offline_guard(self.page)
        self.page.goto(url + "?reset")
        self.page.wait_for_function(KERNEL_IDLE, timeout=90000)

    def run_all(self):
        self.page.evaluate("() => { window.jupyterapp.commands.execute("
                           "'notebook:run-all-cells'); }")

    def wait(self, cond, timeout=60.0, what="condition"):
        t0 = time.time()
        while time.time() - t0 < timeout:
            if cond():
                return
            time.sleep(0.05)
        raise AssertionError(f"timed out waiting for {what}; errors: {self.errors[:5]}")

    def status(self) -> dict:
        line = self.page.locator(".pe-status-line")
        raw = line.first.get_attribute("data-params") if line.count() else None
        return json.loads(raw) if raw else {}

    def close(self):
        self.context.close()


@pytest.mark.parametrize("way", list(CELLS))
def test_lesson_inline_in_jupyterlab_offline(lab, chromium, way):
    nb = Notebook(chromium, f"{lab}/lab/tree/{way}.ipynb")
    try:
        nb.run_all()
        img = nb.page.locator(".pe-final img")
        img.wait_for(timeout=90000)
        nb.wait(lambda: (img.get_attribute("src") or "").startswith("data:image/png"),
                what="the final image")
        nb.wait(lambda: nb.status().get("ks") is not None, what="the status line")
        ks, first = nb.status()["ks"], img.get_attribute("src")
        assert img.evaluate("i => [i.naturalWidth, i.naturalHeight]") == [192, 192]
        handle = nb.page.locator(".pe-ks .noUi-handle")
        handle.focus()
        for _ in range(3):
            handle.press("ArrowRight")
        # the kernel rendered again: a new picture, and the state it was rendered from
        nb.wait(lambda: abs(nb.status().get("ks", ks) - (ks + 0.03)) < 1e-9,
                what="the state after the slider move")
        assert img.get_attribute("src") != first
        nb.page.wait_for_timeout(500)  # (late stylesheet requests would show here)
        assert nb.external == [], f"requests that left the machine: {nb.external[:5]}"
        assert nb.errors == [], nb.errors[:5]
    finally:
        nb.close()
