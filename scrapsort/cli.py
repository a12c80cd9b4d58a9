"""The scrapsort command line.

  scrapsort episode [--scenario NAME_OR_FILE] [--seed N] [--pieces N] [--policy NAME]
                    [--out DIR] [--set YAML]

Every bad input (malformed or unknown scenario fields, missing files, impossible requests) is
answered with one line on stderr and exit code 2.
"""

import argparse
import json
import pathlib
import sys

import yaml

from scrapsort.errors import UserInputError
from scrapsort.scenario import DEFAULT_SCENARIO_NAME, LoadScenario


def _EpisodeCommand(arguments: argparse.Namespace) -> int:
    from scrapsort.episode import RunEpisode  # Imported late: it loads Drake's systems.

    overrides = {}
    if arguments.seed is not None:
        overrides["random_seed"] = arguments.seed
    if arguments.pieces is not None:
        overrides["num_pieces"] = arguments.pieces
    if arguments.policy is not None:
        overrides["episode"] = {"policy": arguments.policy}
    if arguments.set:
        overrides = _MergeOverrides(overrides, arguments.set)
    scenario = LoadScenario(name_or_file=arguments.scenario,
                            overrides=yaml.safe_dump(overrides) if overrides else None)
    out_dir = pathlib.Path(arguments.out) if arguments.out else pathlib.Path(
        "runs", f"episode_seed{scenario.random_seed}")
    summary = RunEpisode(scenario, out_dir, record_replay=not arguments.no_replay)
    print(json.dumps(summary.__dict__, indent=2))
    print(f"run folder: {out_dir}", file=sys.stderr)
    return 0


def _MergeOverrides(overrides: dict, text: str) -> dict:
    try:
        extra = yaml.safe_load(text)
    except yaml.YAMLError:
        raise UserInputError(f"malformed YAML in --set: {text!r}") from None
    if not isinstance(extra, dict):
        raise UserInputError(f"--set must be a YAML mapping: {text!r}")
    merged = dict(overrides)
    for key, value in extra.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = {**merged[key], **value}
        else:
            merged[key] = value
    return merged


def MakeParser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="scrapsort", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    commands = parser.add_subparsers(dest="command", required=True)
    episode = commands.add_parser(
        "episode", help="simulate one sort episode headless and write its run folder")
    episode.add_argument("--scenario", default=DEFAULT_SCENARIO_NAME,
                         help="a scenario name from station.scenarios.yaml, a YAML file, or "
                              "FILE.scenarios.yaml:NAME (default: %(default)s)")
    episode.add_argument("--seed", type=int, help="random seed of the episode (default: 0)")
    episode.add_argument("--pieces", type=int,
                         help="number of scrap pieces (default: the scenario's, 20)")
    episode.add_argument("--policy", help="policy: oracle (default: the best available)")
    episode.add_argument("--out", help="run folder (default: runs/episode_seed<N>)")
    episode.add_argument("--set", help="extra YAML overrides of scenario fields, e.g. "
                                       "'{episode: {max_actions: 10}}'")
    episode.add_argument("--no-replay", action="store_true",
                         help="do not record replay.html (faster)")
    episode.set_defaults(handler=_EpisodeCommand)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = MakeParser()
    arguments = parser.parse_args(argv)
    try:
        return arguments.handler(arguments)
    except UserInputError as error:
        print(f"scrapsort: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
