"""The test sets of the object in rooms, with exact ground truth and their own random streams.

* ``scenes``: the object placed in a room, off-centre, among distractors that may occlude it;
  its box is the box of its visible pixels and its viewpoint is the camera's (theta, phi,
  gamma) in the object's own frame;
* ``shadows``: harder rooms, as a real one can be: cast shadows always on, light from any
  direction down to grazing, strongly textured floors (checkerboards, tiles), the object
  anywhere in the frame and partly outside it, among distractors;
* ``rooms_heldout``: rooms of the evaluation part of the assets split only.

``scenes`` and ``shadows`` share their generator with Checking's backgrounds (in-house);
``rooms_heldout`` shares no source with any training input.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from tqdm import tqdm

from drwlc.core.io import atomic_dir, write_png
from drwlc.core.seeds import STREAM_TEST_ROOMS_HELDOUT, STREAM_TEST_SCENES, STREAM_TEST_SHADOWS, rng_for
from drwlc.formats.coco import CocoBuilder
from drwlc.geometry.boxes import mask_to_box
from drwlc.geometry.viewpoint import look_at_c2w
from drwlc.sim.assets import EVAL_ASSETS, TRAIN_ASSETS, Assets
from drwlc.sim.effects import CameraEffects
from drwlc.sim.lighting import render_lit
from drwlc.sim.rooms import SceneBuilder, SceneSetConfig
from drwlc.sim.simulator import Lighting, Simulator
from drwlc.testsets.framing import (
    object_to_camera,
    pose_fields,
    scene_camera,
    set_intrinsics,
    viewpoint_in_object_frame,
    wide_view,
)


def _make_room_test(cfg: SceneSetConfig, count: int, out_dir: Path, object_urdf: str, effects: CameraEffects,
                    stream: int, name: str, description: str, room, annotate, min_visible: float,
                    min_pixels: int, spread: float, whole_view: tuple[int, float],
                    assets: Assets = TRAIN_ASSETS, occluder_share: float = 0.35) -> None:
    """A test set of the object in rooms, a few camera views a room, partly occluded; exact
    visible boxes. `room(rng, builder, obj_centre)` builds a room and returns its lighting;
    the object's whole silhouette is rendered alone at `whole_view` (size, fov) for the visible
    share; `annotate(lighting, whole, visible_fraction, occluded)` gives the annotation's fields
    beyond the box and pose, in the set's order."""
    rng = rng_for(cfg.seed, stream)
    coco = CocoBuilder(info={"description": description})
    k = set_intrinsics(cfg).opencv_matrix().tolist()
    with atomic_dir(out_dir) as tmp, Simulator(object_urdf) as sim, Simulator(object_urdf) as alone:
        builder = SceneBuilder(sim, exclude=object_urdf, scale=cfg.scale, assets=assets)
        bar = tqdm(total=count, desc=f"test {name}", unit="image")
        i = attempts = 0
        while i < count:
            attempts += 1
            if attempts > 20 * count:
                raise RuntimeError(f"{name} test set: too few usable views; check the scene parameters")
            obj_centre = np.array([*(rng.uniform(-0.8, 0.8, 2) * cfg.scale), sim.resting_height])
            yaw = float(rng.uniform(0, 360))
            lighting = room(rng, builder, obj_centre)
            sim.set_object_pose(obj_centre, yaw)
            alone.set_object_pose(obj_centre, yaw)
            for _ in range(3):  # a few camera views per room
                if i >= count:
                    break
                eye, target = scene_camera(rng, cfg, obj_centre, yaw, spread)
                occluder = rng.random() < occluder_share
                if occluder:
                    builder.place_occluder(rng, eye, obj_centre)
                c2w = look_at_c2w(eye, target)
                out = render_lit(sim, c2w, cfg.size, cfg.fov_deg, lighting)
                silhouette_light = lighting if isinstance(lighting, Lighting) else lighting[0]
                whole = alone.render_world(c2w, *whole_view, silhouette_light)["seg"] == alone.object_id
                visible = out["seg"] == sim.object_id
                if occluder:
                    sim.remove(builder.bodies.pop())
                if whole.sum() < min_pixels or visible.sum() < max(min_pixels, min_visible * whole.sum()):
                    continue
                theta, phi, gamma = viewpoint_in_object_frame(c2w, obj_centre, yaw)
                image, mask = f"images/{i:05d}.png", f"masks/{i:05d}.png"
                write_png(tmp / image, effects.apply(out["rgb"], rng))
                write_png(tmp / mask, visible.astype(np.uint8) * 255)
                image_id = coco.add_image(image, cfg.size, cfg.size, mask_file=mask, K=k)
                coco.add_annotation(image_id, mask_to_box(visible), theta, phi, gamma,
                                    **annotate(lighting, whole, float(visible.sum() / whole.sum()), bool(occluder)),
                                    **pose_fields(*object_to_camera(c2w, obj_centre, yaw)))
                i += 1
                bar.update(1)
        bar.close()
        coco.write(tmp / "annotations.json")


def make_scenes_test(cfg: SceneSetConfig, count: int, out_dir: Path, object_urdf: str,
                     effects: CameraEffects, min_visible: float = 0.4, min_pixels: int = 30) -> None:
    """The object in cluttered rooms, off-centre and partly occluded; exact visible boxes."""
    _make_room_test(cfg, count, out_dir, object_urdf, effects, STREAM_TEST_SCENES, "scenes",
                    "drwlc scenes test set: exact ground truth",
                    room=lambda rng, builder, centre: builder.build_room(rng, keep_clear=centre),
                    annotate=lambda lighting, whole, share, occluded: {
                        "visible_fraction": share, "amodal_bbox": mask_to_box(whole),
                        "occluded_by_distractor": occluded},
                    min_visible=min_visible, min_pixels=min_pixels, spread=0.3, whole_view=(cfg.size, cfg.fov_deg))


def make_shadows_test(cfg: SceneSetConfig, count: int, out_dir: Path, object_urdf: str, effects: CameraEffects,
                      min_visible: float = 0.4, min_pixels: int = 30, spread: float = 1.0) -> None:
    """The object in harsh rooms (see the module docstring); exact visible boxes. The visible
    share counts the silhouette outside the frame too (a wide view of the same camera)."""
    def room(rng, builder, centre):
        builder.build_room(rng, keep_clear=centre, patterned_floor=True)
        return builder.harsh_lighting(rng)

    _make_room_test(cfg, count, out_dir, object_urdf, effects, STREAM_TEST_SHADOWS, "shadows",
                    "drwlc shadows test set: exact ground truth, harsh light", room=room,
                    annotate=lambda lighting, whole, share, occluded: {
                        "visible_fraction": share, "occluded_by_distractor": occluded,
                        "light_elevation_deg": float(np.degrees(np.arcsin(lighting.direction[2])))},
                    min_visible=min_visible, min_pixels=min_pixels, spread=spread,
                    whole_view=wide_view(cfg.size, cfg.fov_deg))


def make_rooms_heldout_test(cfg: SceneSetConfig, count: int, out_dir: Path, object_urdf: str,
                            min_visible: float = 0.4, min_pixels: int = 30) -> None:
    """The object in rooms built only from the evaluation part of the split (`EVAL_ASSETS`): other
    furniture, distractors and textures (scikit-image's texture photos among them), the evaluation
    light models with cast shadows, and the evaluation camera effects; partly occluded in some,
    anywhere in the frame. Exact visible boxes, as `scenes`."""
    from drwlc.sim.effects import EvalCameraEffects

    _make_room_test(cfg, count, out_dir, object_urdf, EvalCameraEffects(), STREAM_TEST_ROOMS_HELDOUT,
                    "rooms_heldout", "drwlc rooms_heldout test set: exact ground truth, evaluation-only assets",
                    room=lambda rng, builder, centre: builder.build_room(rng, keep_clear=centre),
                    annotate=lambda lighting, whole, share, occluded: {
                        "visible_fraction": share, "occluded_by_distractor": occluded},
                    min_visible=min_visible, min_pixels=min_pixels, spread=0.6,
                    whole_view=wide_view(cfg.size, cfg.fov_deg), assets=EVAL_ASSETS, occluder_share=0.4)
