"""Test-suite hooks.

With ``CAMCAL_REQUIRE_DATA=1``, a test skipped because the real data are missing fails instead:
``_shared_data.dataset`` fails by itself, and this hook catches the tests that skip with their
own ``skipif`` on a path under ``../shared/datasets``.
"""

from __future__ import annotations

import pytest
from _shared_data import DATASETS, required


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    if not (report.skipped and required()):
        return
    reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
    if str(DATASETS) in reason:
        report.outcome = "failed"
        report.longrepr = f"{reason} - and CAMCAL_REQUIRE_DATA=1 requires the real data"


@pytest.fixture(scope="module")
def browser():
    """Headless Chromium for a module's page tests (``_browser``: the module skips without it)."""
    from _browser import launch

    with launch() as b:
        yield b
