"""Watching: a strategy picks viewpoints, the NeRF renders them into a watch folder."""
