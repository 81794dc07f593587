"""Tests written against surviving mutants of references (issue 13; tests/README.md)."""
