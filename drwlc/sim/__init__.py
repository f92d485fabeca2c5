"""The pybullet simulator: the true object, rooms and their light, the assets split (train /
eval), camera effects and the backgrounds stage."""
