"""Trifocal-tensor geometry as an HTTP service (see SPEC.md)."""

__version__ = "1.0.0"
