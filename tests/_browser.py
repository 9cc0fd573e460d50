"""The headless Chromium the page tests share (Debian's ``/usr/bin/chromium`` driven by
playwright; playwright's own browser download is not used).

Import this module first in a test file: without Chromium it skips the whole module, before
playwright is imported. The ``browser`` fixture is in ``conftest.py``.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

CHROMIUM = Path(os.environ.get("CAMCAL_CHROMIUM", "/usr/bin/chromium"))
if not CHROMIUM.exists():
    pytest.skip(f"no Chromium at {CHROMIUM} (apt-get install -y chromium chromium-driver)",
                allow_module_level=True)

from playwright.sync_api import sync_playwright  # noqa: E402 - after the skip above

ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]


def launch():
    """The browser, as a context: ``with launch() as b: ...``."""
    import contextlib

    @contextlib.contextmanager
    def ctx():
        with sync_playwright() as p:
            b = p.chromium.launch(executable_path=str(CHROMIUM), args=ARGS)
            try:
                yield b
            finally:
                b.close()

    return ctx()


def open_page(browser, where, width: int = 1200, height: int = 900):
    """Load ``where`` (a path or a URL); returns the page, its console errors and warnings,
    and every request it made."""
    page = browser.new_page(viewport={"width": width, "height": height})
    errors, requests = [], []
    page.on("console", lambda m: errors.append(f"{m.type}: {m.text}")
            if m.type in ("error", "warning") else None)
    page.on("pageerror", lambda e: errors.append(f"pageerror: {e}"))
    page.on("request", lambda r: requests.append(r.url))
    url = where if isinstance(where, str) else Path(where).resolve().as_uri()
    page.goto(url, wait_until="load")
    return page, errors, requests
