"""DVC stage `crop_pose`: CoordNet, the crop pose model, trained on NerfTree crops composited on the
backgrounds (with the object's declared symmetry, capture.symmetry, in its loss).
"""

from drwlc.capture.config import CaptureConfig
from drwlc.core.stage import load_config, run_stage, stage_arguments
from drwlc.croppose.config import CropPoseConfig


def main(argv=None) -> None:
    args = stage_arguments(__doc__, "nerf", "watch", "backgrounds", "out", "reports", argv=argv)
    cfg = load_config(args.params, "crop_pose", CropPoseConfig)
    symmetry = load_config(args.params, "capture", CaptureConfig).symmetry
    from drwlc.croppose.train import run_crop_pose  # lazy: torch only once the params parse

    m = run_crop_pose(cfg, args.nerf, args.watch, args.backgrounds, args.out, args.reports, symmetry,
                      progress=not args.no_progress)
    print(f"crop_pose: held-out rotation error median {m.get('rot_err_median_deg') or float('nan'):.2f} deg, "
          f"{100 * (m.get('found_share') or 0):.0f}% found, {m['train_seconds']:.0f} s training -> {args.out}")


if __name__ == "__main__":
    run_stage(main)
