"""The generated tables of README.md, docs/results.md and docs/pipeline.md: the results from
reports/evaluate/metrics.json, the times from the stages' own reports and reports/machine.json, the
stages from dvc.yaml (which `drwlc dvc-yaml` writes from the stage registry).

A table lives between two marker comments, ``<!-- table:NAME -->`` and ``<!-- /table:NAME -->``;
everything between them is replaced, nothing else is touched. After a pipeline run:

    python -m drwlc.evaluation.docs_tables            # rewrite the tables from this work tree's reports
    python -m drwlc.evaluation.docs_tables --check    # exit 1 if a table differs
    python -m drwlc.evaluation.docs_tables --check --committed   # git HEAD's documents against HEAD's reports

tests/test_docs.py checks the committed documents against the committed reports, so a run that
rewrote this work tree's reports (on another machine, another CPU) leaves the suite passing.

Sets are shown as the metrics hold them (paper, clean, scenes, shadows first, then any other set
evaluate scored, e.g. photos or rooms_heldout), so a new test set appears without an edit here.
The paper's Table 2 numbers (`drwlc.evaluation.paper`) stand beside ours on the `paper` rows only: it
evaluated on its own protocol alone.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import yaml

from drwlc.core.errors import InputError
from drwlc.core.io import atomic_write_text, load_params
from drwlc.evaluation import paper
from drwlc.evaluation.config import ROLLED_SETS, SETS
from drwlc.evaluation.tables import PAPER_STAGE

DOCUMENTS = ("README.md", "docs/results.md", "docs/pipeline.md")
METRICS = "reports/evaluate/metrics.json"
MACHINE = "reports/machine.json"  # the machine the committed reports ran on, written by hand after a run

# (header, metric, decimals, the paper's column when it has one)
AT_A_GLANCE = (("mAP", "map", 3, True), ("AP50", "ap50", 3, False), ("theta median", "theta_median_deg", 2, False),
               ("phi median", "phi_median_deg", 2, False), ("theta mean", "theta_mean_deg", 2, True),
               ("phi mean", "phi_mean_deg", 2, True))
DETECTION_POSE = (("mAP", "map", 3, True), ("AP50", "ap50", 3, False), ("theta mean", "theta_mean_deg", 3, True),
                  ("theta median", "theta_median_deg", 3, False), ("phi mean", "phi_mean_deg", 3, True),
                  ("phi median", "phi_median_deg", 3, False), ("gamma abs", "gamma_abs_err", 3, True),
                  ("gamma rel", "gamma_rel_err", 3, False), ("found", "found_share", 3, False))
SIX_DOF = (("rotation mean", "rot_err_mean_deg", 3, False), ("rotation median", "rot_err_median_deg", 3, False),
           ("translation mean", "trans_err_mean", 3, False),
           ("translation / diameter", "trans_err_rel_diameter", 3, False),
           ("ADD-0.1d", "add_recall", 3, False), ("5 deg 5 cm", "acc_5deg_5cm", 3, False))
SYMMETRY = (("theta mean", "theta_mean_deg", 3, False), ("theta median", "theta_median_deg", 3, False),
            ("theta sym mean", "theta_sym_mean_deg", 3, False), ("theta sym median", "theta_sym_median_deg", 3, False),
            ("rotation sym median", "rot_sym_err_median_deg", 3, False))
BY_SIZE = (("AP50", "ap50", 3, False), ("small", "ap50_small", 3, False), ("medium", "ap50_medium", 3, False),
           ("large", "ap50_large", 3, False), (">= 24 px", "ap50_ge24", 3, False), ("objects", "n_gt", 0, False),
           ("small objects", "n_gt_small", 0, False))
# Roll bins are of the roll's size (degrees either way).
BY_ROLL = (("rotation median", "rot_err_median_deg", 2, False), ("roll < 15", "rot_err_median_roll_0_15_deg", 2, False),
           ("15-30", "rot_err_median_roll_15_30_deg", 2, False), (">= 30", "rot_err_median_roll_30up_deg", 2, False),
           ("visible >= 0.9", "rot_err_median_visible_90up_deg", 2, False),
           ("0.6-0.9", "rot_err_median_visible_60_90_deg", 2, False),
           ("< 0.6", "rot_err_median_visible_0_60_deg", 2, False), ("ADD-0.1d", "add_recall", 3, False))
REFINEMENT = (("share kept", "refined_share", 3, False), ("images", "n_refined_images", 0, False))
# The time a set: the detector's (detect stage) an image, refinement's a detection.
SET_TIMES = (("detection ms an image", "ms_per_image", 0, False),
             ("refinement ms a detection", "refine_ms_per_detection", 0, False))
# A metric's 95% interval (the bootstrap over the set's images, `drwlc.evaluation.bootstrap`) in
# brackets after it: a column whose metric is in INTERVAL_COLUMNS.
INTERVALS = (("AP50", "ap50", 3, False), ("mAP", "map", 3, False), ("theta median", "theta_median_deg", 2, False),
             ("rotation median", "rot_err_median_deg", 2, False), ("ADD-0.1d", "add_recall", 3, False),
             ("objects", "n_gt", 0, False))
INTERVAL_COLUMNS = ("ap50", "map", "theta_median_deg", "rot_err_median_deg", "add_recall")


def cell(m: dict, key: str, digits: int, theirs: float | None = None, interval: bool = False) -> str:
    """The metric (and the paper's number beside it); with `interval`, its 95% interval in brackets
    where the metrics hold one: ``0.953 [0.93, 0.98]``."""
    text = paper.beside(m.get(key), theirs, digits)
    lo, hi = m.get(f"{key}_ci_low"), m.get(f"{key}_ci_high")
    if interval and lo is not None and hi is not None:
        text += f" [{lo:.{digits}f}, {hi:.{digits}f}]"
    return text


def ordered_sets(metrics: dict) -> list[str]:
    """Every set of the metrics: evaluate's own order first, then the others as they come."""
    seen = [s for sets in metrics.values() for s in sets]
    return [s for s in SETS if s in seen] + list(dict.fromkeys(s for s in seen if s not in SETS))


def table(metrics: dict, columns, models=None, strategy: str | None = None, needs: str | None = None,
          leave_out: tuple = (), intervals: tuple = ()) -> str:
    """A markdown table, a row a (model, set): `columns` of that set's metrics, the paper's Table 2
    number in parentheses on the `paper` rows, the 95% interval after the metrics of `intervals`;
    rows without the metric `needs`, and the sets of `leave_out`, are left out."""
    lines = ["| model | set | " + " | ".join(c[0] for c in columns) + " |", "|---" * (len(columns) + 2) + "|"]
    for model in models or list(metrics):
        ref = paper.TABLE2.get((PAPER_STAGE.get(model), strategy))
        for set_name in (s for s in ordered_sets(metrics) if s not in leave_out):
            m = metrics.get(model, {}).get(set_name)
            if not m or (needs is not None and m.get(needs) is None):
                continue
            cells = [cell(m, key, digits, paper.paper_value(ref, key) if theirs and set_name == "paper" else None,
                          key in intervals) for _, key, digits, theirs in columns]
            lines.append(f"| {model} | {set_name} | " + " | ".join(cells) + " |")
    if len(lines) == 2:
        return "(no model and set of these metrics has these numbers)"
    return "\n".join(lines)


# The README's "how good" lines: a group of sets each, as the metrics hold them.
HOW_GOOD = ((("clean",), "On the white backdrop (`clean`)"),
            (("scenes", "shadows"), "In cluttered rooms and harsh light (`scenes`, `shadows`)"),
            (("photos", "rooms_heldout"), "On the held-out sets (`photos`, `rooms_heldout`: no source shared with "
                                          "any training input)"))


def span(values, digits: int) -> str | None:
    """'a' or 'a-b' (the smallest and largest of the known `values`), None when none is known."""
    known = sorted(float(v) for v in values if v is not None)
    if not known:
        return None
    lo, hi = f"{known[0]:.{digits}f}", f"{known[-1]:.{digits}f}"
    return lo if lo == hi else f"{lo}-{hi}"


def params_of(params: str | Path | dict) -> dict:
    """params.yaml's values: the file's (a path) or as given (a dict)."""
    return params if isinstance(params, dict) else load_params(params)


def subject(params: str | Path | dict = "params.yaml") -> str:
    """What the test sets show, for the README's sentence: the simulated object's renders, or a
    folder capture's own held-out frames."""
    capture = params_of(params).get("capture") or {}
    if capture.get("source") == "folder":
        return "the capture's own held-out frames (and its object pasted on photographs)"
    return (f"renders of the simulated {Path(str(capture.get('object') or 'object')).stem} (every set: none is a "
            "photograph of a real object)")


def how_good(metrics: dict, what: str = "the test sets") -> str:
    """The README's summary of the numbers: a sentence on what they are (`what`: what the sets
    show, `subject`), then a line a group of sets (`HOW_GOOD`) with the check model's AP50, mAP
    and share found and the refined pose's medians and means."""
    check, refined = metrics.get("check", {}), metrics.get("refined", {})
    sets = [s for s in ordered_sets(metrics) if s != "paper" and s in check]
    if not sets:
        return "(no set with exact ground truth has been scored)"
    pose = refined if any(refined.get(s, {}).get("theta_median_deg") is not None for s in sets) else check
    name = "refined" if pose is refined else "check"
    lines = [f"In one sentence: on {what}, the check model's boxes score AP50 "
             f"{span([check[s].get('ap50') for s in sets], 2)} and the {name} pose's median azimuth error is "
             f"{span([pose.get(s, {}).get('theta_median_deg') for s in sets], 1)} degrees, from the easiest set to "
             "the hardest.", ""]
    for group, where in HOW_GOOD:
        present = [s for s in group if s in check]
        if not present:
            continue
        spans = lambda model, key, digits: span([model.get(s, {}).get(key) for s in present], digits)  # noqa: E731
        found = span([100 * check[s]["found_share"] for s in present if check[s].get("found_share") is not None], 0)
        line = (f"- {where}: the check model's AP50 {spans(check, 'ap50', 3)}, mAP {spans(check, 'map', 3)}, "
                f"{found}% of the objects found")
        if spans(pose, "theta_median_deg", 2) is not None:
            line += (f"; the {name} pose's theta / phi median {spans(pose, 'theta_median_deg', 2)} / "
                     f"{spans(pose, 'phi_median_deg', 2)} degrees, mean {spans(pose, 'theta_mean_deg', 2)} / "
                     f"{spans(pose, 'phi_mean_deg', 2)}")
        lines.append(line + ".")
    return "\n".join(lines)


def limits(metrics: dict) -> str:
    """The README's numbered limits: small objects in a large frame (the check model on
    photos_scales) and the refined pose under camera roll and occlusion (the held-out sets)."""
    check, refined = metrics.get("check", {}), metrics.get("refined", {})
    lines = []
    scales = check.get("photos_scales", {})
    if scales.get("ap50") is not None:
        small = scales.get("ap50_small")
        lines.append("- **Small objects in a large frame**: images are searched at their own resolution "
                     "([docs/detect.md](docs/detect.md)), but on `photos_scales` (photographs, the object 15-330 px "
                     f"long) AP50 is {scales['ap50']:.2f}" + (f", {small:.2f} under 32 px" if small is not None else "")
                     + " ([by size](docs/results.md#detection-by-object-size)).")
    upright = [refined.get(s, {}).get("rot_err_median_deg") for s in ROLLED_SETS.values()]
    rolled = [refined.get(s, {}).get("rot_err_median_deg") for s in ROLLED_SETS]
    hidden = [refined.get(s, {}).get("rot_err_median_visible_0_60_deg") for s in ROLLED_SETS.values()]
    if span(rolled, 1) and span(upright, 1):
        line = ("- **Camera roll and occlusion**: PnP on the crop measures the roll, yet with the camera rolled up to "
                f"45 degrees the refined rotation median is {span(rolled, 1)} against {span(upright, 1)} upright")
        if span(hidden, 0):
            line += f"; under 60% visible it is {span(hidden, 0)}"
        lines.append(line + " ([by roll, by occlusion](docs/results.md#by-camera-roll-and-by-occlusion)).")
    return "\n".join(lines) or "(no set of these limits has been scored)"


def tables(metrics: dict, strategy: str | None, what: str = "the test sets") -> dict[str, str]:
    """{marker name: markdown} for every generated table (and the README's summary lines)."""
    return {
        "how-good": how_good(metrics, what),
        "limits": limits(metrics),
        # The rolled sets' rows are in docs/results.md ("by-roll"); the README's lines say their numbers.
        "at-a-glance": table(metrics, AT_A_GLANCE, [m for m in ("check", "refined") if m in metrics], strategy,
                             leave_out=tuple(ROLLED_SETS), intervals=("ap50", "theta_median_deg")),
        "detection-pose": table(metrics, DETECTION_POSE, strategy=strategy),
        "six-dof": table(metrics, SIX_DOF, needs="rot_err_mean_deg"),
        "symmetry": table(metrics, SYMMETRY, needs="theta_sym_median_deg"),
        "by-size": table(metrics, BY_SIZE, [m for m in ("learn", "check") if m in metrics]),
        "by-roll": table(metrics, BY_ROLL, [m for m in ("check", "crop", "refined") if m in metrics],
                         needs="rot_err_median_deg"),
        "intervals": table(metrics, INTERVALS, needs="ap50_ci_low", intervals=INTERVAL_COLUMNS),
        "refinement": table(metrics, REFINEMENT, ["refined"] if "refined" in metrics else [],
                            needs="refined_share"),
        "time-sets": table(metrics, SET_TIMES, [m for m in ("learn", "check", "refined") if m in metrics]),
    }


MARKER = re.compile(r"(<!-- table:(?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- /table:(?P=name) -->)", re.S)


def fill(text: str, generated: dict[str, str], where: str = "document") -> str:
    """`text` with the body between each pair of markers replaced by its generated table."""
    def replace(match: re.Match) -> str:
        name = match.group("name")
        if name not in generated:
            raise InputError(f"{where}: unknown table marker {name!r} (known: {', '.join(generated)})")
        return f"{match.group(1)}{generated[name]}\n{match.group(4)}"

    return MARKER.sub(replace, text)


def watch_strategy(params: str | Path | dict = "params.yaml") -> str | None:
    """The watch strategy of params.yaml: which of the paper's Table 2 rows stands beside ours."""
    return (params_of(params).get("watch") or {}).get("strategy")


class Source:
    """Where the documents and reports are read: this work tree's files, or (`committed`, in a git
    work tree whose top is `root`) the versions of git's HEAD."""

    def __init__(self, root: str | Path, committed: bool = False):
        self.root = Path(root)
        self.committed = committed and is_git_top(self.root)

    def text(self, name: str) -> str | None:
        """The file `name` (relative to the root) as text, None when there is none."""
        if self.committed:
            done = subprocess.run(["git", "show", f"HEAD:./{name}"], cwd=self.root, capture_output=True, text=True)
            return done.stdout if done.returncode == 0 else None
        path = self.root / name
        return path.read_text() if path.is_file() else None

    def json(self, name: str) -> dict | None:
        """The JSON file `name`, None when there is none; one InputError line when it does not parse."""
        text = self.text(name)
        try:
            return None if text is None else json.loads(text)
        except json.JSONDecodeError as e:
            raise InputError(f"{self.root / name}: does not parse as JSON ({e})") from None


def is_git_top(root: Path) -> bool:
    """Whether `root` is the top of a git work tree with a HEAD commit."""
    if shutil.which("git") is None:
        return False
    done = subprocess.run(["git", "rev-parse", "--show-toplevel", "--verify", "-q", "HEAD"], cwd=root,
                          capture_output=True, text=True)
    return done.returncode == 0 and Path(done.stdout.splitlines()[0]).resolve() == root.resolve()


def seconds(value) -> str:
    """A stage's recorded seconds, rounded, and in minutes."""
    return f"{value:.0f} s ({value / 60:.1f} min)"


# Each stage's own recorded time: (report, the seconds it gives, what else it records)
STAGE_TIMES = {
    "nerf_fit": ("reports/nerf_fit/metrics.json", lambda m: m.get("stage_seconds"),
                 lambda m: f"the fit {m['fit_seconds']:.0f} s, the bake {m['bake_seconds']:.0f} s; the NerfTree "
                           f"renders a 128 x 128 view in {m['tree_ms_per_view_128']:.0f} ms"),
    "learn": ("reports/learn/metrics.json", lambda m: m.get("train_seconds"),
              lambda m: f"{m['steps']} steps (the training alone)"),
    "check": ("reports/check/metrics.json", lambda m: m.get("seconds"),
              lambda m: f"{m['step']} steps, {m['render_seconds']:.0f} s of it rendering {m['rendered_views']} views"),
    "crop_pose": ("reports/crop_pose/metrics.json",
                  lambda m: m["render_seconds"] + m["train_seconds"] if "train_seconds" in m else None,
                  lambda m: f"rendering {m['render_seconds']:.0f} s, training {m['train_seconds']:.0f} s; PnP on a "
                            f"held-out crop {m['ms_per_crop']:.0f} ms (median)"),
    "detect": ("reports/detect/times.json",
               lambda t: sum(s for sets in t.values() for s in sets.values()),
               lambda t: f"{len(t)} models on {len({s for sets in t.values() for s in sets})} sets; a set's ms an "
                         "image below"),
}


def machine_line(machine: dict | None) -> str:
    """The machine the reports come from and the whole run's time, from reports/machine.json."""
    if not machine:
        return f"(no `{MACHINE}`: the machine and the whole run's time are not recorded)"
    return (f"Recorded on {machine['cpu']}, {machine['cores']} cores, on {machine['date']} (commit "
            f"{machine['commit']}; `{MACHINE}`): a fresh clone's `make run` took {machine['make_run_minutes']} "
            f"minutes, install and every stage included, and `make test` {machine['make_test_minutes']} minutes.")


def stage_names(dvc_text: str | None) -> list[str]:
    """The stages of dvc.yaml, in its order."""
    return list((yaml.safe_load(dvc_text) or {}).get("stages", {})) if dvc_text else []


def time_table(source: Source, metrics: dict) -> str:
    """A row a stage of dvc.yaml: the seconds its own report records, and what else it says."""
    lines = ["| stage | recorded | what the report says |", "|---|---|---|"]
    refine = [m.get("refine_ms_per_detection") for m in metrics.get("refined", {}).values()]
    for name in stage_names(source.text("dvc.yaml")):
        report, total, more = STAGE_TIMES.get(name, (None, None, None))
        values = source.json(report) if report else None
        if values and total(values) is not None:
            lines.append(f"| {name} | {seconds(total(values))} | {more(values)} |")
        elif name == "refine" and span(refine, 0):
            lines.append(f"| {name} | - | {span(refine, 0)} ms a detection (the sets below) |")
        else:
            lines.append(f"| {name} | - | (its report records no time) |")
    return "\n".join(lines)


def stage_table(dvc_text: str | None, params: dict) -> str:
    """A row a stage of dvc.yaml: what it does (its comment there, the registry's summary), what it
    reads and writes besides its code, and the settings it declares (a whole section by its name)."""
    if not dvc_text:
        return "(no dvc.yaml)"
    summaries = dict(re.findall(r"^  (\w+):  # (.*)$", dvc_text, re.M))
    lines = ["| stage | what it does | reads | writes | settings |", "|---|---|---|---|---|"]
    for name, st in yaml.safe_load(dvc_text)["stages"].items():
        reads = [d for d in st.get("deps", []) if d.startswith(("data/", "reports/", "${"))]
        writes = [next(iter(o)) if isinstance(o, dict) else o
                  for key in ("outs", "metrics", "plots") for o in st.get(key, [])]
        lines.append(f"| `{name}` | {summaries.get(name, '')} | {codes(reads)} | {codes(writes)} | "
                     f"{codes(sections(st.get('params', []), params))} |")
    return "\n".join(lines)


def codes(items) -> str:
    return ", ".join(f"`{i}`" for i in items) or "-"


def sections(leaves: list[str], params: dict) -> list[str]:
    """Dotted settings, a section named whole where the stage declares every setting of it."""
    def flat(value, prefix):
        if isinstance(value, dict):
            return [k for key, v in value.items() for k in flat(v, f"{prefix}.{key}")]
        return [prefix]

    out = []
    for leaf in leaves:
        section = leaf.split(".")[0]
        whole = set(flat(params.get(section), section)) <= set(leaves) and section in params
        item = section if whole else leaf
        if item not in out:
            out.append(item)
    return out


def generated(source: Source, metrics_name: str = METRICS) -> dict[str, str]:
    """{marker name: markdown} of every table, from `source`'s reports, params.yaml and dvc.yaml."""
    metrics = source.json(metrics_name)
    if metrics is None:
        raise InputError(f"{source.root / metrics_name}: metrics file not found (run `dvc repro` first)")
    params = yaml.safe_load(source.text("params.yaml") or "") or {}
    return {**tables(metrics, watch_strategy(params), subject(params)),
            "machine": machine_line(source.json(MACHINE)),
            "time-stages": time_table(source, metrics),
            "stages": stage_table(source.text("dvc.yaml"), params)}


def regenerate(root: str | Path, metrics: str = METRICS, check: bool = False, committed: bool = False) -> list[str]:
    """Fill the tables of DOCUMENTS under `root`; returns those that differ (check: nothing is
    written; committed: git HEAD's documents and reports, never written)."""
    source = Source(root, committed)
    tables_now = generated(source, metrics)
    stale = []
    for name in DOCUMENTS:
        text = source.text(name)
        if text is None:
            raise InputError(f"{source.root / name}: document with generated tables not found")
        new = fill(text, tables_now, str(source.root / name))
        if new != text:
            stale.append(name)
            if not check and not source.committed:
                atomic_write_text(source.root / name, new)
    return stale


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m drwlc.evaluation.docs_tables",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--metrics", default=METRICS, help=f"evaluate's metrics (default {METRICS})")
    parser.add_argument("--root", default=".", help="the repository (default: here)")
    parser.add_argument("--check", action="store_true", help="only report stale tables (exit 1)")
    parser.add_argument("--committed", action="store_true",
                        help="with --check: git HEAD's documents against HEAD's reports")
    args = parser.parse_args(argv)
    if args.committed and not args.check:
        parser.error("--committed only checks (add --check)")
    try:
        stale = regenerate(args.root, args.metrics, check=args.check, committed=args.committed)
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    verb = "differ(s) from" if args.check else "rewritten from"
    print(f"{', '.join(stale) or 'no document'} {verb} {args.metrics}", file=sys.stderr)
    return 1 if args.check and stale else 0


if __name__ == "__main__":
    sys.exit(main())
