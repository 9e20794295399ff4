"""Benchmarks of the trifocal estimators (issue 27): scenes, a scipy reference fit, the measures
of docs/conventions.md §4 evaluated independently of app/, and the entry script run.py."""
