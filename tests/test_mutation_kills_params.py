"""Tests written against surviving mutants of params (issue 13; tests/README.md)."""
