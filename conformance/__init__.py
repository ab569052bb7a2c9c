"""fpo-ref's conformance vectors (``v1/``) and example adapters (``adapters/``); docs/conformance.md."""
