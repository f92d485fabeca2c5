"""DVC stage `detect`: every model on every evaluation set, the results kept for refine and evaluate.

`--models` names each model and its checkpoint: learn=data/learn/model.pt,check=data/check/model.pt;
`--test` the test sets, `--paper` the paper_set stage's set, `--extra` your own test images,
`--out` the detections' folder, `--times` the seconds each took (a report).
"""

from drwlc.core.machine import machine
from drwlc.core.stage import load_config, run_stage, stage_arguments
from drwlc.evaluation.config import EvaluateConfig
from drwlc.evaluation.detect_stage import run_detect
from drwlc.evaluation.models import model_paths


def main(argv=None) -> None:
    args = stage_arguments(__doc__, "models", "test", "paper", "extra", "out", "times", argv=argv)
    cfg = load_config(args.params, "evaluate", EvaluateConfig)
    run_detect(cfg, machine(), model_paths(args.models), args.test, args.paper, args.extra, args.out,
               args.times)


if __name__ == "__main__":
    run_stage(main)
