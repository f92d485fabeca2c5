"""DVC stage `paper_set`: the paper protocol's evaluation set, NerfTree renders boxed by Eqs. 3 and 4.

`--nerf` the NerfTree, `--watch` the watch folder (its camera), `--out` the set's folder.
"""

from drwlc.core.stage import load_config, run_stage, stage_arguments
from drwlc.evaluation.config import EvaluateConfig
from drwlc.evaluation.paper_stage import run_paper_set
from drwlc.labels.config import LabelBoxesConfig


def main(argv=None) -> None:
    args = stage_arguments(__doc__, "nerf", "watch", "out", argv=argv)
    cfg = load_config(args.params, "evaluate", EvaluateConfig)
    run_paper_set(cfg, load_config(args.params, "label_boxes", LabelBoxesConfig), args.nerf, args.watch, args.out)


if __name__ == "__main__":
    run_stage(main)
