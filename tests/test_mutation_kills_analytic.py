"""Tests written against surviving mutants of analytic (issue 13; tests/README.md)."""
