"""Drawing detections and viewpoints on images, for overlays and report figures."""

from __future__ import annotations

import cv2
import numpy as np


def draw_detections(rgb: np.ndarray, detections: list[dict], color=(0, 220, 0),
                    inset: np.ndarray | None = None) -> np.ndarray:
    """A copy of an RGB uint8 image with each detection's box and (theta, phi, gamma) drawn;
    `inset`, if given, is pasted in the top-left corner (e.g. a render at the predicted pose)."""
    out = np.ascontiguousarray(rgb.copy())
    h, w = out.shape[:2]
    scale = max(0.3, min(w, h) / 400)
    thick = max(1, int(round(min(w, h) / 200)))
    if inset is not None:
        side = max(16, min(w, h) // 3)
        small = cv2.resize(inset, (side, side), interpolation=cv2.INTER_AREA)
        out[:side, :side] = small
        cv2.rectangle(out, (0, 0), (side - 1, side - 1), (255, 255, 255), 1)
    for d in detections:
        x, y, bw, bh = (int(round(v)) for v in d["bbox"])
        cv2.rectangle(out, (x, y), (x + bw, y + bh), color, thick)
        text = f"{d['theta']:.0f} {d['phi']:.0f} {d['gamma']:.2f}"
        cv2.putText(out, text, (x, max(y - 3, 8)), cv2.FONT_HERSHEY_SIMPLEX, scale, color, thick, cv2.LINE_AA)
    return out


def pose_inset(renderer, detection: dict, fov_deg: float, size: int = 96) -> np.ndarray:
    """The renderer's view (e.g. the NerfTree) from a detection's predicted pose, uint8 RGB."""
    pose = np.array([[detection["theta"], detection["phi"], detection["gamma"]]])
    rgb = renderer.render_viewpoints(pose, size, fov_deg)["rgb"][0]
    rgb = rgb.detach().cpu().numpy() if hasattr(rgb, "detach") else np.asarray(rgb)
    return (np.clip(rgb, 0, 1) * 255).round().astype(np.uint8)
