"""Shared fixtures."""

from __future__ import annotations

import ctypes
import os
import select
import shutil
import signal
import subprocess
from collections.abc import Iterator

import pytest
from hypothesis import settings

XVFB_START_TIMEOUT_S = 20.0

# The property tests draw the same examples on every run ("ci", the default), so that a run
# of the suite is reproducible; ``pytest --hypothesis-profile=explore`` draws new ones.
settings.register_profile("ci", derandomize=True, database=None)
settings.register_profile("explore", derandomize=False)
settings.load_profile("ci")


@pytest.fixture(scope="session")
def x_display() -> Iterator[str]:
    """An X display for ``RenderEngineGl``: the session's own, else a private ``Xvfb``.

    Skips the test when there is neither (``RenderEngineGl`` opens an X display; VTK does not).
    The server outlives the fixture and ends with the test process: Drake keeps its GL context,
    and the X connection under it, until the process exits.
    """
    if os.environ.get("DISPLAY"):
        yield os.environ["DISPLAY"]
        return
    xvfb = shutil.which("Xvfb")
    if xvfb is None:
        pytest.skip("RenderEngineGl needs an X display; neither DISPLAY nor Xvfb is available")
    read_end, write_end = os.pipe()
    server = subprocess.Popen(
        [xvfb, "-displayfd", str(write_end), "-screen", "0", "640x480x24", "-nolisten", "tcp"],
        pass_fds=(write_end,),
        preexec_fn=_end_with_parent,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    os.close(write_end)
    with os.fdopen(read_end) as pipe:
        # Xvfb writes its display number once it is ready (closing the pipe if it dies).
        ready, _, _ = select.select([pipe], [], [], XVFB_START_TIMEOUT_S)
        number = pipe.readline().strip() if ready else ""
    if not number:
        server.kill()
        pytest.skip("Xvfb did not start")
    os.environ["DISPLAY"] = f":{number}"
    yield os.environ["DISPLAY"]


@pytest.fixture(scope="session")
def gl_display(x_display: str) -> str:
    """``x_display`` on which ``RenderEngineGl`` starts (skips when this machine's OpenGL
    cannot make a context there, e.g. no Mesa drivers)."""
    from pydrake.geometry import MakeRenderEngineGl, RenderEngineGlParams

    try:
        MakeRenderEngineGl(RenderEngineGlParams())
    except RuntimeError as error:
        pytest.skip(f"RenderEngineGl cannot start on display {x_display}: {error}")
    return x_display


def _end_with_parent() -> None:
    """In the child before exec: SIGTERM it when the parent (the test process) exits."""
    pr_set_pdeathsig = 1
    ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, signal.SIGTERM)


#: Debian's chromium, driven headless by Playwright (never Playwright's own browser download).
CHROMIUM = "/usr/bin/chromium"
#: Flags known to work headless here: no sandbox (root in a container), WebGL on SwiftShader,
#: and nothing that reaches the network on its own.
CHROMIUM_ARGS = (
    "--no-sandbox",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
)


@pytest.fixture(scope="session")
def chromium_browser():
    """A headless chromium (Playwright ``Browser``; each launch has a fresh profile).

    Skips the test when Playwright is not installed or there is no chromium (``.ci/run``
    installs Debian's). The browser is closed, and Playwright's driver stopped, at the end of
    the session.
    """
    sync_api = pytest.importorskip(
        "playwright.sync_api", reason="the browser tests need Playwright (pip install playwright)"
    )
    executable = CHROMIUM if os.access(CHROMIUM, os.X_OK) else shutil.which("chromium")
    if executable is None:
        pytest.skip(f"the browser tests need chromium ({CHROMIUM}; apt-get install chromium)")
    with sync_api.sync_playwright() as playwright:
        browser = playwright.chromium.launch(
            executable_path=executable, headless=True, args=list(CHROMIUM_ARGS)
        )
        try:
            yield browser
        finally:
            browser.close()
