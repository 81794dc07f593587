"""Tests written against surviving mutants of reproduce (issue 13; tests/README.md)."""
