"""Analyses built on the ISO evaluator: sensitivity, workspace maps, test-point design."""
