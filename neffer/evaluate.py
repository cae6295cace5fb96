"""``python -m neffer.evaluate RUN_DIR [eval=NAME] [eval.KEY=VALUE ...] [--out DIR]``: evaluate
a finished run's trained robots on a suite of episodes.

The run's learner, reflex-only control and designed robot of every seed (from its
``checkpoint.pt``; tuned templates from its ``templates.pt``) run every episode of the suite
(default: the run's own ``eval``, ``light`` for runs that had none) in one lockstep batch,
frozen. Writes into ``--out`` (default RUN_DIR):

- ``evaluation.json``: one record per agent x episode (``agent``, ``seed``, ``layout``,
  ``level``, ``start``, ``targets_per_1000``, ``collisions_per_1000``, ``cells_visited``, and the
  normalised scores of its seed and layout: ``targets_score``, ``collision_ratio``), the
  denominators, the primary endpoint and per level the means and the learner's score;
- ``evaluation_paths.png``: the first seed's robots on the first episode of a few levels;

and prints the table and the verdict per level. A bad argument exits with status 2 and a
message naming it; Ctrl-C exits with status 130 and writes nothing (the evaluation takes
minutes, and a cut episode has no score).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["main"]

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130


def _parse(argv: Sequence[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m neffer.evaluate",
                                description=__doc__.split("\n\n")[0].split(": ", 1)[1])
    p.add_argument("run_dir", type=Path, help="a run directory of python -m neffer")
    p.add_argument("overrides", nargs="*",
                   help="eval=light|full|heldout|procedural, eval.KEY=VALUE (e.g. eval.starts=2)")
    p.add_argument("--out", type=Path, default=None, help="where to write (default RUN_DIR)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--threads", type=int, default=None,
                   help="torch's intra-op threads (default: the run's threads)")
    return p.parse_args(list(argv))


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Evaluate the run (module docstring); returns what ``evaluation.json`` holds."""
    args = _parse(sys.argv[1:] if argv is None else argv)
    from neffer.config import ConfigError
    from neffer.evaluation.trained import (
        evaluate_experiment,
        load_run,
        report,
        suite_episodes,
        table_lines,
        verdict_lines,
        write_outputs,
    )
    from neffer.world import LayoutError

    try:
        run = load_run(args.run_dir, args.overrides)
        suite = run.parts.suite
        if suite.empty:
            raise ValueError("eval=none: the suite has no episodes; name one (eval=light)")
        episodes = suite_episodes(run.parts)
    except (FileNotFoundError, ConfigError, LayoutError, ValueError) as exc:
        print(f"neffer.evaluate: error: {exc}", file=sys.stderr)
        sys.exit(EXIT_USAGE)
    import torch

    torch.set_num_threads(run.parts.threads if args.threads is None else max(1, args.threads))
    t0 = time.perf_counter()
    try:
        evaluation = evaluate_experiment(run.parts, run.agent, run.pruned, run.seeds,
                                         run.groups, episodes,
                                         progress_bar=not args.no_progress)
    except KeyboardInterrupt:  # an episode cut short scores nothing: nothing is written
        print("\nneffer.evaluate: interrupted; nothing written (the run is as it was)",
              file=sys.stderr)
        sys.exit(EXIT_INTERRUPTED)
    wall = time.perf_counter() - t0
    rep = report(evaluation, suite)
    rep["run"] = str(run.run_dir)
    rep["wall_time_s"] = wall
    out = run.run_dir if args.out is None else args.out
    out.mkdir(parents=True, exist_ok=True)
    written = write_outputs(out, evaluation, rep, run.parts.world)
    robots = len(evaluation.entrants) * len(episodes)
    print(f"\nneffer evaluation: suite {suite.name}, {len(episodes)} episodes x "
          f"{len(evaluation.entrants)} robots ({len(run.seeds)} seed(s)), {wall:.1f} s")
    print("\n".join(table_lines(rep)))
    pe = rep.get("primary_endpoint")
    if pe:
        print(f"  primary endpoint: learner's normalised targets score on "
              f"{', '.join(pe['levels'])}: {pe['mean']:+.3f} [{pe['lo']:+.3f}, {pe['hi']:+.3f}] "
              f"(t, over {pe['n']} {pe['over']})")
    lines = verdict_lines(rep)
    if lines:
        print("  verdict (normalised targets score: 0 the reflexes alone, 1 the designed "
              "controller; 95% t interval):")
        print("\n".join(lines))
    print(f"  {robots} robot-episodes; wrote {', '.join(p.name for p in written)} in {out}")
    return rep


if __name__ == "__main__":
    main()
