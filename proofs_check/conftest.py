"""Dump the claims ledger at the end of a run (see ``proofs_check/ledger.py``)."""

from proofs_check import ledger


def pytest_sessionfinish(session, exitstatus):
    ledger.dump()
