"""Test-only helpers for the pipeline engine tests (toy project in a temporary directory)."""
