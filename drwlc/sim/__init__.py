"""The pybullet simulator: the true object, rooms and their light, the assets split (train /
eval), camera effects, procedural textures and the backgrounds stage."""
