"""Benchmark of the default sort episode: wall time, simulated time and real-time factor.

Runs `scrapsort episode` on the given scenario and seeds (without the replay, whose recording
is not part of the simulation cost unless --with-replay is given) and prints one JSON line per
episode plus a Markdown summary for the README.

  python scripts/benchmark_episode.py [--scenario default] [--seeds 0] [--with-replay]
"""

import argparse
import json
import pathlib
import tempfile

from scrapsort.episode import RunEpisode
from scrapsort.scenario import LoadScenario


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default="default", help="scenario name or file")
    parser.add_argument("--seeds", default="0", help="comma-separated seeds (default: 0)")
    parser.add_argument("--with-replay", action="store_true",
                        help="also record replay.html (measures the recording's cost too)")
    parser.add_argument("--out", help="keep the run folders here (default: a temporary folder)")
    arguments = parser.parse_args()
    root = pathlib.Path(arguments.out or tempfile.mkdtemp(prefix="scrapsort_benchmark_"))
    rows = []
    for seed in (int(text) for text in arguments.seeds.split(",")):
        scenario = LoadScenario(name_or_file=arguments.scenario,
                                overrides=f"{{random_seed: {seed}}}")
        summary = RunEpisode(scenario, root / f"seed{seed}",
                             record_replay=arguments.with_replay, show_progress=False)
        rows.append(summary)
        print(json.dumps(summary.__dict__), flush=True)
    print()
    print("| seed | pieces sorted / total | actions (grasps + pushes) | sim time (s) | "
          "wall time (s) | real-time factor | s per successful pick |")
    print("|---|---|---|---|---|---|---|")
    for summary in rows:
        print(f"| {summary.scenario_seed} | {summary.pieces_sorted_correctly} / "
              f"{summary.pieces_total} | {summary.actions} ({summary.grasps} + "
              f"{summary.pushes}) | {summary.sim_time_s:.1f} | {summary.wall_time_s:.1f} | "
              f"{summary.real_time_factor:.2f} | {summary.seconds_per_grasp} |")


if __name__ == "__main__":
    main()
