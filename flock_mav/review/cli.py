"""`flock-mav review`: read runs, print the metrics table, write metrics.json, PNG plots and HTML."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from flock_mav.errors import ParameterError
from flock_mav.review import html_report, plots, replay, verdict
from flock_mav.review.analyze import ReviewOptions, metrics_document, review
from flock_mav.review.load import load_runs
from flock_mav.review.table import format_rows, rows


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of `flock-mav review`."""
    p.add_argument("paths", nargs="+", metavar="RUN_DIR_OR_TLOG",
                   help="run folders, tlogs (together: one run) or engine traces (JSON Lines)")
    p.add_argument("--compare", action="store_true", help="each path is a run; print them side by side")
    p.add_argument("--html", metavar="FILE", help="write one self-contained HTML report here")
    p.add_argument("--json", metavar="FILE", help="write the metrics (metrics.json) here")
    p.add_argument("--plots", metavar="DIR", help="write the PNG plots into this folder")
    p.add_argument("--replay", metavar="FILE",
                   help="write the animated replay alone here (self-contained HTML; the report embeds it too)")
    p.add_argument("--d", type=float, metavar="M", help="polygon edge d (default: the run's parameters)")
    p.add_argument("--eps-r", type=float, metavar="M", help="epsilon_r of Definition 15 (default: the run's)")
    p.add_argument("--xi", type=float, metavar="M", help="xi of Definition 12 (default: the run's)")
    p.add_argument("--k", type=int, help="the k the algorithm assumed (default: the run's)")
    p.add_argument("--suspect-after", type=int, metavar="N",
                   help="Algorithm 1's suspicion threshold (default: the algorithm's rule, else k)")
    p.add_argument("--contact", type=float, metavar="M",
                   help="distance that counts as a contact (default: 1e-9 m for engine runs, none for logs)")
    p.add_argument("--samples", type=int, default=4000, help="trajectory samples for separation series")
    p.add_argument("--formation-samples", type=int, default=400, help="samples for the formation series")


def options_from_args(args: argparse.Namespace) -> ReviewOptions:
    """Translate parsed options (errors name the option)."""
    if args.samples < 2:
        raise ParameterError("--samples", "must be >= 2", args.samples)
    if args.formation_samples < 1:
        raise ParameterError("--formation-samples", "must be >= 1", args.formation_samples)
    for name in ("d", "eps_r", "xi", "contact"):
        v = getattr(args, name)
        if v is not None and not v > 0:
            raise ParameterError(f"--{name.replace('_', '-')}", "must be > 0", v)
    return ReviewOptions(max_samples=args.samples, formation_samples=args.formation_samples, d_m=args.d,
                         eps_r_m=args.eps_r, xi_m=args.xi, k=args.k, suspect_after=args.suspect_after,
                         contact_m=args.contact)


def run(args: argparse.Namespace) -> int:
    """Review every run named; exit 0 when all were read (a cut-short log is still reviewed)."""
    opts = options_from_args(args)
    if args.compare and len(args.paths) < 2:
        raise ParameterError("--compare", "needs at least two runs", args.paths)
    records = load_runs(args.paths, separate=args.compare)
    reviews = [review(r, opts) for r in records]
    tables = [rows(r.metrics) for r in reviews]
    if args.compare:
        titles = [", ".join(Path(p).name for p in r.record.paths) for r in reviews]
        print(format_rows(tables, titles, width=44))
    else:
        for i, t in enumerate(tables):
            if i:
                print()
            print(format_rows([t]))
    if args.json:
        Path(args.json).write_text(json.dumps(metrics_document(reviews), indent=2) + "\n", encoding="utf-8")
        print(f"metrics: {args.json}", file=sys.stderr)
    if args.replay:
        if len(reviews) != 1:
            raise ParameterError("--replay", "replays one run (give one run, without --compare)", args.paths)
        doc = replay.replay_data(reviews[0])
        text = replay.page(doc, f"{verdict.run_name(reviews[0].record)}: replay")
        Path(args.replay).write_text(text, encoding="utf-8")
        print(f"replay: {args.replay} ({len(doc['t'])} frames, {replay.size_text(len(text.encode()))})",
              file=sys.stderr)
    if args.plots or args.html:
        pngs = [plots.render(r) for r in reviews]
        if args.plots:
            written = []
            for i, images in enumerate(pngs):
                written += plots.write(images, args.plots, prefix=f"run{i + 1}-" if len(pngs) > 1 else "")
            shown = ", ".join(str(p) for p in written) or "none (no positions in these logs)"
            print(f"plots: {shown}", file=sys.stderr)
        if args.html:
            text = html_report.report(reviews, pngs, pictures=html_report.PICTURES)
            Path(args.html).write_text(text, encoding="utf-8")
            print(f"report: {args.html}", file=sys.stderr)
    return 0
