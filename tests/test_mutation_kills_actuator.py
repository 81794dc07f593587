"""Tests written against surviving mutants of actuator (issue 13; tests/README.md)."""
