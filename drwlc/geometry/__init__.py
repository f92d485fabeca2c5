"""Geometry: the viewpoint convention (theta, phi, gamma), 6-DoF poses, cameras, symmetry, boxes."""
