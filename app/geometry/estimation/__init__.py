"""Estimation of the trifocal tensor from point, line and segment correspondences (SPEC §4).

Modules: ``_normalise`` (Hartley's normalisation per view), ``linear`` (the normalised linear
solution), ``algebraic`` (Hartley & Zisserman alg. 16.2), ``robust`` (MSAC from minimal samples);
``measures`` and ``gold`` (the optimal triangulation, residuals and the gold-standard fit).
"""
