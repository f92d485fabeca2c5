"""The evaluation part's light models, and renders under several lights (light adds up)."""

from __future__ import annotations

import numpy as np

from drwlc.sim.assets import EVAL_LIGHTS
from drwlc.sim.simulator import Lighting, Simulator


def eval_lighting(rng: np.random.Generator) -> list[Lighting]:
    """One of the evaluation part's light models (`EVAL_LIGHTS`), as the lights to sum (pybullet's
    TinyRenderer draws one directional light a render; `render_lit` adds renders up), shadows on:
    ``coloured`` a strongly tinted light, ``two_lights`` two lights from different sides in two
    colours, ``dim`` little ambient light and a strong low light."""
    def light(elevation_range, tint, ambient, diffuse):
        a, e = rng.uniform(0, 2 * np.pi), rng.uniform(*elevation_range)
        return Lighting(direction=(np.cos(a) * np.cos(e), np.sin(a) * np.cos(e), np.sin(e)),
                        color=tuple(float(v) for v in tint), ambient=float(ambient), diffuse=float(diffuse),
                        specular=float(rng.uniform(0.0, 0.3)), shadow=True)

    model = EVAL_LIGHTS[rng.integers(len(EVAL_LIGHTS))]
    if model == "coloured":
        tint = rng.uniform(0.35, 1.0, 3)
        return [light((0.3, 1.3), tint / tint.max(), rng.uniform(0.3, 0.6), rng.uniform(0.3, 0.7))]
    if model == "two_lights":
        return [light((0.2, 1.2), 1.0 - rng.uniform(0, 0.5, 3), rng.uniform(0.15, 0.3), rng.uniform(0.25, 0.45))
                for _ in range(2)]
    return [light((0.1, 0.6), 1.0 - rng.uniform(0, 0.2, 3), rng.uniform(0.1, 0.25), rng.uniform(0.6, 0.9))]


def render_lit(sim: Simulator, c2w_world: np.ndarray, size: int, fov_deg: float, lights) -> dict:
    """`Simulator.render_world` under one Lighting or a list of them (their renders added up:
    light is additive, and each light's ambient share was drawn for a sum)."""
    if isinstance(lights, Lighting):
        return sim.render_world(c2w_world, size, fov_deg, lights)
    outs = [sim.render_world(c2w_world, size, fov_deg, light) for light in lights]
    total = np.sum([o["rgb"].astype(np.float32) for o in outs], axis=0)
    return {**outs[0], "rgb": np.clip(np.round(total), 0, 255).astype(np.uint8)}
