"""Trifocal-tensor geometry as an HTTP service (see docs/conventions.md).

Importing it changes nothing in the process: ``python -m app`` tunes its processes
(app/runtime).
"""

__version__ = "1.0.0"
