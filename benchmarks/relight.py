"""Relighting a fitted NerfTree against the simulator's truth under other lights.

    python benchmarks/relight.py [--nerf data/nerf] [--views 6] [--size 128] [--threads 1]

For `--views` viewpoints at the rig radius (spread over azimuth, elevations 10-60 degrees),
renders the demo object with pybullet's TinyRenderer under the rig's light (`capture` of
params.yaml: light_direction, ambient 0.6, diffuse 0.35, specular 0.05, shadows on) and
under each light of `drwlc.nerf.relight.FIGURE_LIGHTS` that TinyRenderer can draw (white
ambient), and the tree (torch path, with normals). Reports, per light, the PSNR (dB, whole
image) against the simulator of the baked render (the rig's light left in) and of the relit
one, and the PSNR of the rig-light relit render against the baked render (whole image, and
on the object's pixels only: tree alpha > 0.5). The rig's light is params.yaml's default
(`drwlc.nerf.relight.RIG_DEFAULT`). Prints JSON.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from drwlc.nerf import load_renderer, read_meta  # noqa: E402
from drwlc.nerf.relight import FIGURE_LIGHTS, RIG_DEFAULT, relight_with  # noqa: E402


def psnr(a: torch.Tensor, b: torch.Tensor) -> float:
    return -10.0 * math.log10(max(float(((a - b) ** 2).mean()), 1e-12))


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nerf", default="data/nerf")
    ap.add_argument("--views", type=int, default=6)
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    from drwlc.rig import DEFAULT_OBJECT
    from drwlc.sim import Lighting, Simulator

    meta = read_meta(args.nerf)
    renderer = load_renderer(args.nerf)
    n = args.views
    vp = np.stack([np.linspace(0, 360, n, endpoint=False) + 17.0, np.linspace(10, 60, n),
                   np.full(n, meta["rig_radius"])], 1)
    out = renderer.render_viewpoints(vp, args.size, meta["fov_deg"], normals=True)
    rgb, alpha, normals = out.rgb.clamp(0, 1), out.alpha, out.normals
    rig = RIG_DEFAULT
    lights = [("rig", rig)] + [(name, l) for name, l in FIGURE_LIGHTS if l.ambient_colour == (1.0, 1.0, 1.0)]
    same = relight_with(rgb, alpha, normals, rig, rig)
    solid = alpha > 0.5
    rows = {"rig_relit_vs_baked_psnr": round(psnr(same, rgb), 2),
            "rig_relit_vs_baked_object_psnr": round(psnr(same[solid], rgb[solid]), 2)}
    with Simulator(DEFAULT_OBJECT) as sim:
        for name, light in lights:
            sim_light = Lighting(direction=light.direction, color=light.colour, ambient=light.ambient,
                                 diffuse=light.diffuse)
            truth = torch.from_numpy(sim.render_viewpoints(vp, args.size, meta["fov_deg"], sim_light)[0]).float() / 255
            relit = relight_with(rgb, alpha, normals, light, rig)
            rows[name] = {"baked_vs_sim_psnr": round(psnr(rgb, truth), 2),
                          "relit_vs_sim_psnr": round(psnr(relit, truth), 2)}
    print(json.dumps(rows, indent=1))
    return rows


if __name__ == "__main__":
    main()
