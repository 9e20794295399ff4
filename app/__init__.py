"""Trifocal-tensor geometry as an HTTP service (see SPEC.md)."""
