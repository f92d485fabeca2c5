"""The crop pose model: a detection's crop to its visible mask and dense object coordinates
(CoordNet, trained on NerfTree renders), and the full 6-DoF pose from them by PnP-RANSAC.

views (training crops rendered in the crop's own camera) -> augment (backgrounds, occluders,
light) -> loss (symmetry-aware) -> model -> train (the crop_pose stage) -> pnp (the estimator
refinement and `drwlc detect` use).
"""
