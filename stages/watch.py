"""DVC stage `watch`: render the NeRF from the strategy's viewpoints into the watch folder."""

from drwlc.core.machine import machine
from drwlc.core.stage import load_config, run_stage, stage_arguments
from drwlc.watch.config import WatchConfig
from drwlc.watch.stage import run_watch


def main(argv=None) -> None:
    args = stage_arguments(__doc__, "nerf", "rig", "out", argv=argv)
    cfg = load_config(args.params, "watch", WatchConfig)
    count = run_watch(cfg, args.nerf, args.rig, args.out, progress=not args.no_progress, workers=machine().workers)
    print(f"watch: {count} {cfg.strategy} views at {cfg.size}px -> {args.out}")


if __name__ == "__main__":
    run_stage(main)
