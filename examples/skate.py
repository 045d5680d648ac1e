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
from chester_qp.app.files import OutputFolder
from chester_qp.app.plots import save_figures
from chester_qp.app.progress import ProgressBar
from chester_qp.app.render import render_rollout
from chester_qp.app.summary import format_summary, run_labels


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
    # The files go into args.out together once all are written (summary.json last,
    # recording each file's SHA-256): interrupted, the folder keeps the previous run.
    with OutputFolder(args.out) as out:
        rollouts = []
        for mode in modes:
            with ProgressBar(f"skate {mode}") as bar:
                rollouts.append(
                    scenario.run(
                        duration=args.duration, mode=mode, solver=args.solver, progress=bar
                    )
                )

        # One summary dict per run; format_summary puts several side by side.
        summaries = [rollout.summary() for rollout in rollouts]
        print(format_summary(summaries))

        # A log per run (Rollout.load reads it back), the figures with every run drawn
        # on the same axes, and the videos.
        staged = [
            rollout.save(out.staging / (f"log_{rollout.mode}.npz" if args.compare else "log.npz"))
            for rollout in rollouts
        ]
        staged += save_figures(rollouts, out.staging)
        if args.video:
            for rollout in rollouts:
                name = f"skate_{rollout.mode}.mp4" if args.compare else "skate.mp4"
                with ProgressBar(f"render {name}") as bar:
                    staged.append(
                        render_rollout(rollout, scenario, out.staging / name, progress=bar)
                    )
        if args.compare:
            written = out.commit(staged, dict(zip(run_labels(rollouts), summaries)), True)
        else:
            written = out.commit(staged, summaries[0])
    print(f"\nwrote {len(written)} files into {args.out}/: " + ", ".join(p.name for p in written))


if __name__ == "__main__":
    try:
        main()
    except cq.ChesterError as error:  # an unknown mode or solver: say which, exit 2
        print(f"skate.py: error: {error}", file=sys.stderr)
        sys.exit(2)
