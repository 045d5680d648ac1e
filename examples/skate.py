"""Chester skates: run tasks/skate.toml and write the report's figures.

    python examples/skate.py                  # strict priorities (hqp) with daqp, 20 s
    python examples/skate.py --mode dls       # the report's damped pseudoinverse
    python examples/skate.py --compare        # hqp and dls on the same axes
    python examples/skate.py --video          # also render runs/skate/skate.mp4

Everything a run needs (tasks, gains, prescribed motion) is in tasks/skate.toml;
this script only runs it and writes what it recorded.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import chester_qp as cq
from chester_qp.app.plots import save_figures
from chester_qp.app.progress import ProgressBar
from chester_qp.app.render import render_rollout
from chester_qp.app.summary import format_summary, save_summary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mode", default="hqp", help="hqp, weighted or dls (default hqp)")
    parser.add_argument("--solver", default="daqp", help="QP backend (default daqp)")
    parser.add_argument("--duration", type=float, default=20.0, help="seconds (default 20)")
    parser.add_argument("--out", type=Path, default=Path("runs/skate"), help="output folder")
    parser.add_argument("--compare", action="store_true", help="run hqp and dls, side by side")
    parser.add_argument("--video", action="store_true", help="render an MP4 of each run")
    args = parser.parse_args()

    scenario = cq.load_scenario("skate")  # tasks/skate.toml
    modes = ["hqp", "dls"] if args.compare else [args.mode]
    rollouts = []
    for mode in modes:
        with ProgressBar(f"skate {mode}") as bar:
            rollouts.append(
                scenario.run(duration=args.duration, mode=mode, solver=args.solver, progress=bar)
            )

    # One summary dict per run; format_summary puts several side by side.
    summaries = [rollout.summary() for rollout in rollouts]
    print(format_summary(summaries))

    # Files: a log per run (Rollout.load reads it back), the summaries, the figures
    # with every run drawn on the same axes.
    for rollout in rollouts:
        name = f"log_{rollout.mode}.npz" if args.compare else "log.npz"
        rollout.save(args.out / name)
    save_summary(summaries if args.compare else summaries[0], args.out / "summary.json")
    figures = save_figures(rollouts, args.out)
    print(f"\nwrote {len(figures)} figures, the logs and summary.json into {args.out}/")

    if args.video:
        for rollout in rollouts:
            video = args.out / (f"skate_{rollout.mode}.mp4" if args.compare else "skate.mp4")
            with ProgressBar(f"render {video.name}") as bar:
                render_rollout(rollout, scenario, video, progress=bar)
            print(f"wrote {video}")


if __name__ == "__main__":
    try:
        main()
    except cq.ChesterError as error:  # an unknown mode or solver: say which, exit 2
        print(f"skate.py: error: {error}", file=sys.stderr)
        sys.exit(2)
