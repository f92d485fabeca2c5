"""DVC stage `evaluate`: the scores of the detect and refine stages' outputs on every set, the
reports and tables (with the object's declared symmetry, capture.symmetry, also the errors modulo it).

`--models` names each model and its checkpoint: learn=data/learn/model.pt,check=data/check/model.pt;
`--detections` and `--times` the detect stage's folder and times, `--refined` and
`--refine-times` the refine stage's folder and times, `--nerf` the NerfTree (the figures),
`--watch` the watch folder, `--test`, `--paper`, `--extra` the sets, `--reports` the reports' folder.
"""

from drwlc.capture.config import CaptureConfig
from drwlc.core.machine import machine
from drwlc.core.stage import load_config, run_stage, stage_arguments
from drwlc.evaluation.config import EvaluateConfig
from drwlc.evaluation.models import model_paths
from drwlc.evaluation.stage import run_evaluate


def main(argv=None) -> None:
    args = stage_arguments(__doc__, "models", "detections", "times", "refined", "refine_times", "nerf", "watch",
                           "test", "paper", "extra", "reports", argv=argv)
    cfg = load_config(args.params, "evaluate", EvaluateConfig)
    run_evaluate(cfg, machine(), model_paths(args.models), args.detections, args.times, args.refined,
                 args.refine_times, args.nerf, args.watch, args.test, args.paper, args.extra, args.reports,
                 symmetry=load_config(args.params, "capture", CaptureConfig).symmetry)


if __name__ == "__main__":
    run_stage(main)
