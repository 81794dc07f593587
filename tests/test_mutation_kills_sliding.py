"""Tests written against surviving mutants of sliding (issue 13; tests/README.md)."""
