"""Headless Chromium for the tests that look at the HTML report in a browser.

The report's browser tests need Debian's ``chromium`` (``apt-get install chromium``; CI
installs it). ``TLFR_CHROMIUM`` names another binary.
"""

import os
import re
import shutil
import subprocess

import pytest

#: Names the binary goes by, tried in order after ``TLFR_CHROMIUM``.
NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def find_chromium():
    """The Chromium binary, or a test failure that says how to install it."""
    named = os.environ.get("TLFR_CHROMIUM")
    candidates = [named] if named else list(NAMES)
    for name in candidates:
        path = shutil.which(name)
        if path:
            return path
    pytest.fail(
        "this test needs headless Chromium: install it (Debian: apt-get install chromium) "
        f"or set TLFR_CHROMIUM; looked for {', '.join(candidates)} on PATH"
    )


def run_headless(page, profile, extra_args=(), timeout=120):
    """Loads ``page`` (a path) in headless Chromium with ``extra_args``; returns the console
    messages it logged and its stdout."""
    args = [
        find_chromium(), "--headless", "--no-sandbox", "--disable-gpu",
        "--disable-background-networking", "--disable-component-update", "--disable-sync",
        "--no-first-run", f"--user-data-dir={profile}", "--enable-logging=stderr", "--v=0",
        "--virtual-time-budget=5000", *extra_args, page.as_uri(),
    ]
    proc = subprocess.run(args, capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return re.findall(r":CONSOLE[^\]]*\] (.*)", proc.stderr), proc.stdout
