"""What a run's world looks like, without any simulator: surfaces (analytic height and
normal), wiping paths, and the time profiles of desired force and environment stiffness.

Importable without MuJoCo: the 1-D model and the arm share these definitions.
"""
