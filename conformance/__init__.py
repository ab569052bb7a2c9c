"""Example adapters of fpo-ref's conformance suite (``adapters/``); docs/conformance.md.

The vectors themselves are package data of :mod:`fpo_ref.conformance`
(``fpo_ref/conformance/vectors/v1``, ``v2``), so that they ship with the wheel.
"""
