"""Tests written against surviving mutants of analytic_plant (issue 13; tests/README.md)."""
