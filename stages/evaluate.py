"""DVC stage `evaluate`: the learn and check models on the paper protocol, the test sets of
`--test` and your own test images under `--extra` (with the object's declared symmetry,
capture.symmetry, also the errors modulo it).

`--models` names each model and its checkpoint: learn=data/learn/model.pt,check=data/check/model.pt;
`--crop-pose` the crop_pose stage's model (refinement's PnP start and the `crop` row).
"""

from drwlc.capture.config import CaptureConfig
from drwlc.core.errors import InputError
from drwlc.core.stage import load_config, run_stage, stage_arguments
from drwlc.evaluation.config import EvaluateConfig
from drwlc.evaluation.stage import run_evaluate
from drwlc.labels.config import LabelBoxesConfig
from drwlc.refine.config import RefineConfig


def main(argv=None) -> None:
    args = stage_arguments(__doc__, "models", "nerf", "watch", "test", "extra", "reports", "crop_pose",
                           argv=argv)
    try:
        models = dict(item.split("=", 1) for item in args.models.split(","))
    except ValueError:
        raise InputError(f"--models={args.models!r} must be name=checkpoint[,name=checkpoint...]") from None
    run_evaluate(load_config(args.params, "evaluate", EvaluateConfig),
                 load_config(args.params, "label_boxes", LabelBoxesConfig),
                 load_config(args.params, "refine", RefineConfig), models, args.nerf, args.watch, args.test,
                 args.reports, symmetry=load_config(args.params, "capture", CaptureConfig).symmetry, extra=args.extra,
                 crop_pose=args.crop_pose)


if __name__ == "__main__":
    run_stage(main)
