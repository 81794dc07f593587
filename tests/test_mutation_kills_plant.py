"""Tests written against surviving mutants of plant (issue 13; tests/README.md)."""
