"""Tests written against surviving mutants of scenario (issue 13; tests/README.md)."""
