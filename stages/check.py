"""DVC stage `check`: fine-tune the learn model jointly with the frozen NerfTree and backgrounds.

Also runs under torchrun (`torchrun --standalone --nproc_per_node 2 stages/check.py ...`).
"""

from drwlc.check.config import CheckConfig
from drwlc.core.stage import load_config, run_stage, stage_arguments


def main(argv=None) -> None:
    args = stage_arguments(__doc__, "model", "nerf", "watch", "backgrounds", "out", "resume_dir", "reports",
                           argv=argv)
    cfg = load_config(args.params, "check", CheckConfig)
    from drwlc.check.train import run_check  # lazy: torch only once the params parse

    m = run_check(cfg, args.model, args.nerf, args.watch, args.backgrounds, args.out, args.resume_dir, args.reports,
                  progress=not args.no_progress)
    if m is not None:
        print(f"check: {m['step']} steps, {m.get('rendered_views', 0)} NerfTree views "
              f"({100 * m.get('render_share', 0):.0f}% of the time rendering) -> {args.out}")


if __name__ == "__main__":
    run_stage(main)
