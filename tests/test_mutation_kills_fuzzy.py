"""Tests written against surviving mutants of fuzzy (issue 13; tests/README.md)."""
