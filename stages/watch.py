"""DVC stage `watch`: render the NeRF from the strategy's viewpoints into the watch folder."""

from drwlc.cli_support import load_config, run_stage, stage_arguments
from drwlc.watch import WatchConfig, run_watch


def main(argv=None) -> None:
    args = stage_arguments(__doc__, "nerf", "rig", "out", argv=argv)
    cfg = load_config(args.params, "watch", WatchConfig)
    count = run_watch(cfg, args.nerf, args.rig, args.out, progress=not args.no_progress)
    print(f"watch: {count} {cfg.strategy} views at {cfg.size}px -> {args.out}")


if __name__ == "__main__":
    run_stage(main)
