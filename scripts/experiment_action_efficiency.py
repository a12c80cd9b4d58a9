"""Sec. VI-D: actions needed to clear and sort the tray, learned policy vs engineered baseline.

    python scripts/experiment_action_efficiency.py --out runs/action_efficiency \
        [--scenario default] [--trials 5] [--pieces 20] [--policies gn,heuristic] [--workers 2]

The paper: 5 trials x 20 mixed pieces = 100 pieces; the learned push-grasp policy needed 115
actions, the engineered baseline 239 (100 is the bare minimum). Each policy runs the same seeds
(0 .. trials-1) as a campaign (`scrapsort campaign`, resumable) in RUN/<policy>/, without
replays; the table counts actions and pushes per piece, grasp success, the pieces sorted and
each bin's purity, from the campaigns' analysis (`scrapsort analyze`).
"""

import argparse
import json
import pathlib
import sys

import yaml

from scrapsort.analysis import Analyze
from scrapsort.campaign import RunCampaign


def _Percent(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:.1f}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default="runs/action_efficiency")
    parser.add_argument("--scenario", default="default")
    parser.add_argument("--trials", type=int, default=5)
    parser.add_argument("--pieces", type=int, default=20)
    parser.add_argument("--policies", default="gn,heuristic")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--set", help="extra YAML overrides of scenario fields")
    arguments = parser.parse_args()
    out = pathlib.Path(arguments.out)
    overrides = yaml.safe_dump({**(yaml.safe_load(arguments.set or "{}") or {}),
                                "num_pieces": arguments.pieces}, default_flow_style=True)
    rows, results = [], {}
    for policy in [name for name in arguments.policies.split(",") if name]:
        RunCampaign(scenario=arguments.scenario, seeds=list(range(arguments.trials)),
                    policy=policy, workers=arguments.workers, out=out / policy,
                    overrides=overrides, record_replay=False)
        analysis = Analyze(out / policy)
        results[policy] = analysis
        purity = ", ".join(f"{name} {_Percent(value)}"
                           for name, value in analysis["purity_per_bin"].items())
        rows.append(
            f"| {policy} | {analysis['pieces_sorted_correctly']} / {analysis['pieces']} | "
            f"{analysis['actions']} | {analysis['pushes']} | "
            f"{analysis['actions_per_piece'] or 0:.2f} | "
            f"{_Percent(analysis['grasp_success_rate'])} | "
            f"{purity} | {len(analysis['episodes_failed'])} |")
    table = ("| policy | pieces sorted correctly | actions | pushes | actions per piece | "
             "grasp success (%) | bin purity (%) | episodes failed |\n"
             "|---|---|---|---|---|---|---|---|\n" + "\n".join(rows))
    print(table)
    (out / "action_efficiency.md").write_text(table + "\n")
    (out / "action_efficiency.json").write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
