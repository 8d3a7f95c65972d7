"""`LEROBOT_JITI_TEST_DEADLINE` (set by `.ci/run` for the long run): tests not started by then are skipped."""

from __future__ import annotations

import time

import pytest

from tests import conftest


def test_tests_after_the_deadline_are_skipped_with_the_reason(monkeypatch, request):
    monkeypatch.setenv(conftest.DEADLINE_VARIABLE, str(time.time() + 600))
    conftest.pytest_runtest_setup(request.node)  # before it: runs
    monkeypatch.setenv(conftest.DEADLINE_VARIABLE, str(time.time() - 1))
    with pytest.raises(pytest.skip.Exception, match="CI's time budget ran out"):
        conftest.pytest_runtest_setup(request.node)
    monkeypatch.delenv(conftest.DEADLINE_VARIABLE)
    conftest.pytest_runtest_setup(request.node)  # unset (the default run): never skipped
