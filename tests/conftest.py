"""Shared fixtures: a check that nothing is left running (the helpers themselves are in tests/helpers/)."""

from __future__ import annotations

import pytest
from helpers.commands import processes_mentioning


@pytest.fixture
def no_orphans():
    """Yields a list to add run ids to; afterwards asserts no process mentions any of them."""
    run_ids: list[str] = []
    yield run_ids
    leftovers = [p for rid in run_ids for p in processes_mentioning(rid)]
    for proc in leftovers:
        proc.kill()
    assert not leftovers, f"processes left running: {[p.pid for p in leftovers]}"
