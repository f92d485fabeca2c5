"""Relighting a NerfTree render: divide the capture rig's light out of the baked colour, shade anew.

The tree's colour is what the rig saw, so the rig's light is baked in. The simulated rig is
pybullet's TinyRenderer under one directional light (`drwlc.sim.simulator.Lighting`): a surface of
albedo a with unit normal n shows, per channel,

    c = a * (ambient + diffuse * max(0, n . l) * colour)       (l: unit vector toward the light)

(plus a small view-dependent specular term, 0.05 by default, and TinyRenderer's shadow
factor, neither modelled here: both stay in the albedo estimate, so self-shadowed parts
keep some of the rig's darkening). Given a render's colour, alpha and normal map
(``render_c2w(..., normals=True)``), `albedo` takes the background out of the composite
(rgb = alpha * c + (1 - alpha) * background), divides the rig's shading out and clamps to
[0, 1] (`MAX_ALBEDO`); `relight` shades that albedo under a new `Light` and composites it back. Under the rig's
own light `relight` returns the render itself except where the clamp bit (albedo > 1: the
colour is brighter than the rig's shading of that normal explains).

Where the rig's light is known: the capture stage records it in the rig's transforms.json
(``lighting``) and `rig_light` reads it there. A real capture (``capture.source: folder``)
has no record; then the light is assumed **uniform** (`UNIFORM`: shading 1 from every
direction, so the baked colour is taken as the albedo, and a relit render adds the new light's
shading to the colour as captured). That is right for an object captured under diffuse room
light and wrong, by the capture light's own shading, for one lit from one side.

Checking (composites under random lights) and refinement can use `relight` on any render
output: ``relight(out.rgb, out.alpha, out.normals, light_dir, ambient, diffuse, colour, rig=...)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from drwlc.core.errors import InputError
from drwlc.core.io import read_json, save_figure

WHITE = (1.0, 1.0, 1.0)
MIN_ALPHA = 1e-3  # below this a pixel holds no surface to take an albedo from
# The albedo ceiling: 1 is physical, and measured on the demo tree (docs/experiments.md) no
# worse than none: a low light from the other side 26.62 dB against the simulator (1.67, i.e.
# no ceiling under the rig's ambient 0.6: 26.49), overhead 27.38 (27.50); the rig's own light
# then reproduces the baked object pixels at 33.8 dB instead of exactly.
MAX_ALBEDO = 1.0


@dataclass(frozen=True)
class Light:
    """A directional light plus ambient: `direction` a world vector toward the light (any length),
    `colour` the directional light's RGB, `ambient` and `diffuse` the TinyRenderer coefficients,
    `ambient_colour` the ambient term's RGB (TinyRenderer's ambient is white)."""

    direction: tuple = (0.6, 0.4, 1.0)
    colour: tuple = WHITE
    ambient: float = 0.6
    diffuse: float = 0.35
    ambient_colour: tuple = WHITE

    def checked(self, where: str = "light") -> "Light":
        """This light with a unit direction; InputError naming `where` on a zero or non-finite
        direction, a negative coefficient or a colour that is not 3 values in [0, 10]."""
        d = _vector(self.direction, f"{where}.direction")
        n = float(np.linalg.norm(d))
        if not n > 1e-9:
            raise InputError(f"{where}.direction={list(self.direction)!r} must be a non-zero 3-vector "
                             "(toward the light)")
        for name in ("ambient", "diffuse"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 <= v <= 10.0:
                raise InputError(f"{where}.{name}={v!r} must be a number in [0, 10]")
        colour = _vector(self.colour, f"{where}.colour")
        ambient_colour = _vector(self.ambient_colour, f"{where}.ambient_colour")
        for name, c in (("colour", colour), ("ambient_colour", ambient_colour)):
            if not ((c >= 0.0) & (c <= 10.0)).all():
                raise InputError(f"{where}.{name}={c.tolist()!r} must be 3 values in [0, 10]")
        return Light(tuple((d / n).tolist()), tuple(colour.tolist()), float(self.ambient), float(self.diffuse),
                     tuple(ambient_colour.tolist()))


# The simulated rig's light (`drwlc.sim.simulator.Lighting` defaults, capture.light_direction of params.yaml).
RIG_DEFAULT = Light()
# A real capture's assumed light: uniform, so the baked colour is the albedo (module docstring).
UNIFORM = Light(direction=(0.0, 0.0, 1.0), ambient=1.0, diffuse=0.0)


def _vector(v, where: str) -> np.ndarray:
    try:
        a = np.asarray(v, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"{where}={v!r} must be 3 numbers") from None
    if a.shape != (3,) or not np.isfinite(a).all():
        raise InputError(f"{where}={v!r} must be 3 finite numbers")
    return a


def rig_light(rig_folder) -> Light:
    """The light the rig in `rig_folder` was captured under: its transforms.json's ``lighting``
    (written by the simulated capture), or `UNIFORM` for a capture without one (a real capture)."""
    path = Path(rig_folder) / "transforms.json"
    doc = read_json(path, "transforms.json")
    rec = doc.get("lighting") if isinstance(doc, dict) else None
    if rec is None:
        return UNIFORM
    if not isinstance(rec, dict) or "direction" not in rec:
        raise InputError(f"{path}: lighting must be an object with direction, color, ambient, diffuse")
    return Light(direction=tuple(rec["direction"]), colour=tuple(rec.get("color", WHITE)),
                 ambient=rec.get("ambient", RIG_DEFAULT.ambient),
                 diffuse=rec.get("diffuse", RIG_DEFAULT.diffuse)).checked(f"{path}: lighting")


def _unit(normals: torch.Tensor) -> torch.Tensor:
    n = normals.norm(dim=-1, keepdim=True)
    return torch.where(n > 1e-6, normals / n.clamp(min=1e-6), torch.zeros_like(normals))


def shading(normals: torch.Tensor, light: Light) -> torch.Tensor:
    """Per-channel shading (..., 3) of normals (..., 3) (any length; zero: ambient only) under
    `light` (checked): ambient * ambient_colour + diffuse * max(0, n . l) * colour."""
    light = light.checked()
    n = _unit(normals.float())
    d = torch.tensor(light.direction, dtype=n.dtype)
    lambert = (n @ d).clamp(min=0.0)[..., None]
    return (light.ambient * torch.tensor(light.ambient_colour, dtype=n.dtype)
            + light.diffuse * lambert * torch.tensor(light.colour, dtype=n.dtype))


def albedo(rgb, alpha, normals, rig: Light, background=WHITE, max_albedo: float = MAX_ALBEDO) -> torch.Tensor:
    """Albedo estimate (..., 3) in [0, max_albedo] of a render: rgb (..., 3) composited on
    `background`, alpha (...), normals (..., 3), with the rig's shading divided out; 0 where
    alpha < 1e-3."""
    rgb, alpha, normals = (torch.as_tensor(np.asarray(v) if not isinstance(v, torch.Tensor) else v).float()
                           for v in (rgb, alpha, normals))
    bg = torch.as_tensor(background, dtype=rgb.dtype).reshape(-1).expand(3)
    a = alpha[..., None]
    surface = (rgb - (1.0 - a) * bg) / a.clamp(min=MIN_ALPHA)
    s = shading(normals, rig).clamp(min=1e-3)
    return torch.where(a >= MIN_ALPHA, (surface / s).clamp(0.0, max_albedo), torch.zeros_like(rgb))


def relight_with(rgb, alpha, normals, light: Light, rig: Light, background=WHITE,
                 max_albedo: float = MAX_ALBEDO) -> torch.Tensor:
    """`relight` with the new light as a `Light` (e.g. one with a coloured ambient term)."""
    light = light.checked()
    a = torch.as_tensor(np.asarray(alpha) if not isinstance(alpha, torch.Tensor) else alpha).float()[..., None]
    alb = albedo(rgb, alpha, normals, rig, background, max_albedo)
    n = torch.as_tensor(np.asarray(normals) if not isinstance(normals, torch.Tensor) else normals).float()
    bg = torch.as_tensor(background, dtype=alb.dtype).reshape(-1).expand(3)
    return (a * alb * shading(n, light) + (1.0 - a) * bg).clamp(0.0, 1.0)


def relight(rgb, alpha, normals, light_dir, ambient: float = 0.6, diffuse: float = 0.35, colour=WHITE, *,
            rig: Light, background=WHITE, max_albedo: float = MAX_ALBEDO) -> torch.Tensor:
    """A render re-shaded under a new directional light plus ambient.

    rgb (..., 3) in [0, 1] composited on `background`, alpha (...), normals (..., 3) (world
    frame, any length: a render's ``normals``), `light_dir` a world direction toward the new
    light, `ambient` / `diffuse` its coefficients, `colour` its RGB; `rig` the light the tree
    was captured under (`rig_light`); `max_albedo` the albedo estimate's ceiling (`MAX_ALBEDO`).
    Returns rgb (..., 3) in [0, 1] on the same background.
    A zero or non-finite direction, a negative coefficient or a bad colour: InputError.
    """
    return relight_with(rgb, alpha, normals, Light(light_dir, colour, ambient, diffuse), rig, background, max_albedo)


# ---- the figure -------------------------------------------------------------------------
# The three lights beside the rig's in reports/nerf_fit/relit.png: from the other side, low;
# from straight above; a warm light from behind.
FIGURE_LIGHTS = (
    ("other side, low", Light(direction=(-0.7, -0.6, 0.35), ambient=0.35, diffuse=0.75)),
    ("overhead", Light(direction=(0.0, 0.0, 1.0), ambient=0.45, diffuse=0.6)),
    ("warm, behind", Light(direction=(-0.8, 0.5, 0.6), colour=(1.0, 0.72, 0.45), ambient=0.3,
                           diffuse=0.85, ambient_colour=(0.75, 0.8, 1.0))),
)


def figure_camera(c2w: torch.Tensor, azimuth: float = 40.0, elevation: float = 30.0) -> int:
    """Index of the camera (N, 4, 4) nearest the (azimuth, elevation) in degrees about the
    origin, the rig centre (a three-quarter view for the figure)."""
    pos = c2w[:, :3, 3].double()
    r = pos.norm(dim=-1).clamp(min=1e-9)
    elev = torch.rad2deg(torch.asin((pos[:, 2] / r).clamp(-1, 1)))
    az = torch.rad2deg(torch.atan2(pos[:, 1], pos[:, 0])) % 360.0
    daz = (az - azimuth).abs()
    daz = torch.minimum(daz, 360.0 - daz)
    return int(torch.argmin((elev - elevation).abs() + daz * math.cos(math.radians(elevation))))


def _object_window(alpha: torch.Tensor, margin: float = 0.15) -> tuple[slice, slice]:
    """A square window (rows, cols) around the pixels of alpha (H, W) > 0.05, plus `margin` of
    its side (the whole image when nothing is there): the object is small in a rig view."""
    h, w = alpha.shape
    ys, xs = torch.nonzero(alpha > 0.05, as_tuple=True)
    if ys.numel() == 0:
        return slice(0, h), slice(0, w)
    cy, cx = (float(ys.min()) + float(ys.max())) / 2.0, (float(xs.min()) + float(xs.max())) / 2.0
    half = min(max(float(ys.max() - ys.min()), float(xs.max() - xs.min())) * (0.5 + margin) + 1.0, h / 2.0, w / 2.0)
    y0 = int(round(min(max(cy - half, 0.0), h - 2 * half)))
    x0 = int(round(min(max(cx - half, 0.0), w - 2 * half)))
    side = int(round(2 * half))
    return slice(y0, y0 + side), slice(x0, x0 + side)


@torch.no_grad()
def relit_figure(renderer, c2w: torch.Tensor, intrinsics, rig: Light, path, lights=FIGURE_LIGHTS) -> dict:
    """One view of `renderer` from the camera of `c2w` (N, 4, 4) nearest a three-quarter view
    (`figure_camera`): its normal map, then relit under the rig's light and each of `lights`,
    written to `path` (PNG, atomically). Returns the PSNR (dB) of the relit render under the
    rig's light against the baked render ({"relit_rig_vs_baked_psnr": ...})."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    bg = renderer.background
    cams = torch.as_tensor(c2w, dtype=torch.float32).reshape(-1, 4, 4)
    cam = cams[figure_camera(cams)]
    out = renderer.render_c2w(cam[None], None, intrinsics=intrinsics, normals=True)
    rgb, alpha, normals = out.rgb[0].clamp(0, 1), out.alpha[0], out.normals[0]
    panels = [("normals", (0.5 + 0.5 * _unit(normals)) * alpha[..., None] + (1.0 - alpha[..., None]) * bg)]
    same = relight_with(rgb, alpha, normals, rig, rig, bg)
    mse = float(((same - rgb) ** 2).mean().clamp(min=1e-12))
    psnr = -10.0 * math.log10(mse)
    panels.append((f"rig's light ({psnr:.0f} dB vs baked)", same))
    panels += [(name, relight_with(rgb, alpha, normals, light, rig, bg)) for name, light in lights]
    rows, cols = _object_window(alpha)
    fig, axes = plt.subplots(1, len(panels), figsize=(2.0 * len(panels), 2.35), squeeze=False)
    for ax, (title, img) in zip(axes[0], panels):
        ax.imshow(img[rows, cols].clamp(0, 1).numpy())
        ax.set_title(title, fontsize=7)
        ax.axis("off")
    fig.suptitle("nerf_fit: the NerfTree relit (albedo = baked colour / rig shading)", fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)
    return {"relit_rig_vs_baked_psnr": round(psnr, 2)}
