"""DVC stage `nerf_fit`: fit the E-NeRF to the rig capture and bake it into a NerfTree."""

from drwlc.core.stage import load_config, run_stage, stage_arguments
from drwlc.nerf.config import NerfFitConfig


def main(argv=None) -> None:
    args = stage_arguments(__doc__, "rig", "heldout", "out", "reports", "resume_dir", argv=argv)
    cfg = load_config(args.params, "nerf_fit", NerfFitConfig)
    from drwlc.nerf.pipeline import run_nerf_fit  # lazy: torch only once the params parse

    m = run_nerf_fit(cfg, args.rig, args.heldout, args.out, args.reports, args.resume_dir,
                     progress=not args.no_progress)
    detail = (f"held-out PSNR network {m['network']['psnr']:.2f} / tree {m['tree']['psnr']:.2f} dB"
              if "tree" in m else m["note"])
    print(f"nerf_fit: {detail}, fit {m['fit_seconds']:.0f} s -> {args.out}")


if __name__ == "__main__":
    run_stage(main)
