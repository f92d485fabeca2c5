"""DVC stage `learn`: train DETR-DR on the watch renders and their labels.

Trains into the resume folder (DVC removes the output folder before a run, so an interrupted
`dvc repro` resumes there) and copies the finished model out; under torchrun with
learn.nproc > 1 (`drwlc.detr.train.launch`).
"""

from drwlc.core.stage import load_config, run_stage, stage_arguments
from drwlc.detr.config import LearnConfig


def main(argv=None) -> None:
    args = stage_arguments(__doc__, "labels", "watch", "out", "resume_dir", "reports", argv=argv)
    cfg = load_config(args.params, "learn", LearnConfig)
    from drwlc.detr.train import run_learn  # lazy: torch only once the params parse

    m = run_learn(cfg, args.labels, args.watch, args.out, args.resume_dir, args.reports, progress=not args.no_progress)
    print(f"learn: {m['steps']} steps in {m['train_seconds']:.0f} s -> {args.out}")


if __name__ == "__main__":
    run_stage(main)
