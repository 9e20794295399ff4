"""Benchmarks of the trifocal estimators (issue 27): scenes, a scipy reference fit, the SPEC §4
measures evaluated independently of app/, and the entry script run.py."""
