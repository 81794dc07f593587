"""Tests written against surviving mutants of estimator (issue 13; tests/README.md)."""
