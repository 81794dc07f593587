"""Tests that kill mutmut's survivors in twmr_mj/controllers/adaptive.py (tests/README.md,
"Mutation testing"): the Plestan et al. 2010 adaptation law and its ABSMC / ABFSMC loops."""
