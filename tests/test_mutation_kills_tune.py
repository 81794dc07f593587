"""Tests written against surviving mutants of tune (issue 13; tests/README.md)."""
