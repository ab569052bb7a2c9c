"""Example adapters for ``python -m fpo_ref.conformance check`` (docs/conformance.md)."""
