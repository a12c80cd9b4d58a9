"""Campaign throughput: episodes per hour with 1 and 2 workers, against running the same
episodes one after another in one process. Usage:

    python scripts/benchmark_campaign.py [--episodes 4] [--out runs/campaign_benchmark]

Each episode is the `small` scenario (4 scattered pieces, oracle, no replay). The runner's
overhead is (1-worker campaign wall time - sequential wall time) / sequential wall time: the
cost of spawning a worker process, importing Drake there and building each diagram anew.
"""

import argparse
import json
import pathlib
import shutil
import sys
import time

from scrapsort.campaign import RunCampaign
from scrapsort.episode import RunEpisode
from scrapsort.scenario import LoadScenario

SCENARIO = "small"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=4)
    parser.add_argument("--out", default="runs/campaign_benchmark")
    arguments = parser.parse_args()
    out = pathlib.Path(arguments.out)
    shutil.rmtree(out, ignore_errors=True)
    seeds = list(range(arguments.episodes))
    started = time.perf_counter()
    for seed in seeds:
        scenario = LoadScenario(name_or_file=SCENARIO, overrides=f"{{random_seed: {seed}}}")
        RunEpisode(scenario, out / "sequential" / f"seed_{seed}", record_replay=False,
                   show_progress=False)
    sequential = time.perf_counter() - started
    rows = {"sequential (one process)": sequential}
    for workers in (1, 2):
        started = time.perf_counter()
        results = RunCampaign(scenario=SCENARIO, seeds=seeds, policy=None, workers=workers,
                              out=out / f"workers_{workers}", record_replay=False,
                              progress=False)
        assert all(r.status == "done" for r in results), results
        rows[f"campaign, {workers} worker{'s' if workers > 1 else ''}"] = (
            time.perf_counter() - started)
    figures = {name: {"wall_s": round(wall, 1),
                      "episodes_per_hour": round(3600 * len(seeds) / wall, 1)}
               for name, wall in rows.items()}
    figures["runner_overhead_1_worker"] = round(
        (rows["campaign, 1 worker"] - sequential) / sequential, 3)
    print(json.dumps(figures, indent=2))
    lines = ["| run | wall time (s) | episodes per hour |", "|---|---|---|"]
    lines += [f"| {name} | {f['wall_s']} | {f['episodes_per_hour']} |"
              for name, f in figures.items() if isinstance(f, dict)]
    print("\n".join(lines), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
