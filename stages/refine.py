"""DVC stage `refine`: the refined model's detections of each set's first images, refined by
render-and-compare from the crop pose model's PnP pose too; the refinements and crop poses kept.

`--detections` the detect stage's folder, `--nerf` the NerfTree, `--watch` the watch folder (its
camera), `--test`, `--paper`, `--extra` the sets, `--crop-pose` the crop_pose stage's model,
`--out` the refinements' folder, `--times` the time each took (a report).
"""

from drwlc.core.machine import machine
from drwlc.core.stage import load_config, run_stage, stage_arguments
from drwlc.evaluation.config import EvaluateConfig
from drwlc.evaluation.refine_stage import run_refine
from drwlc.refine.config import RefineConfig


def main(argv=None) -> None:
    args = stage_arguments(__doc__, "detections", "nerf", "watch", "test", "paper", "extra", "crop_pose", "out",
                           "times", argv=argv)
    cfg = load_config(args.params, "evaluate", EvaluateConfig)
    refine_cfg = load_config(args.params, "refine", RefineConfig)
    run_refine(cfg, refine_cfg, machine(), args.detections, args.nerf, args.watch, args.test,
               args.paper, args.extra, args.out, args.times, crop_pose=args.crop_pose)


if __name__ == "__main__":
    run_stage(main)
