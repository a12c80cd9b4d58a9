"""The scrapsort command line.

  scrapsort episode [--scenario NAME_OR_FILE] [--seed N] [--pieces N] [--policy NAME]
                    [--out DIR] [--set YAML]
  scrapsort dataset --scenario NAME --images N --seed S --out DIR
  scrapsort evaluate --model {color,svm-hsv,svm-rgb,maskrcnn} --dataset DIR [--train DIR]
                     [--load-model FILE] [--close-look FILE] [--aluminium-check FILE]
                     [--out DIR]
  scrapsort fit-aluminium-check --dataset DIR [--dataset DIR2] [--split train|test]
                                [--load-model CKPT] --out FILE
  scrapsort train-close-look --dataset DIR [--dataset DIR2] --out DIR [--load-model CKPT]
                             [--config {default,tiny}] [--epochs N] [--seed S] [--threads T]
  scrapsort train-maskrcnn --dataset DIR --config {default,paper,tiny} --out DIR [--epochs N]
                           [--seed S] [--threads T] [--init CKPT]
  scrapsort train-gn --scenario NAME --config {default,tiny,paper} --out DIR --grasps N
                     [--seed S] [--threads T] [--set YAML] [--training YAML] [--init CKPT]
  scrapsort campaign --scenario NAME --episodes N --seeds A:B --policy P --workers K --out DIR
                     [--ray [ADDRESS]]
  scrapsort analyze DIR [--compare DIR2] [--out REPORT_DIR]
  scrapsort label --data DIR [--host 127.0.0.1] [--port 8765] [--classes A,B] [--model FILE]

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


def _EpisodeScenario(arguments: argparse.Namespace):
    """The scenario of ``episode``'s (and ``trace``'s) --scenario, --seed, --pieces, --policy
    and --set."""
    overrides = {}
    if arguments.seed is not None:
        overrides["random_seed"] = arguments.seed
    if arguments.pieces is not None:
        overrides["num_pieces"] = arguments.pieces
    if arguments.policy is not None:
        overrides["episode"] = {"policy": arguments.policy}
    if arguments.set:
        overrides = _MergeOverrides(overrides, arguments.set)
    return LoadScenario(name_or_file=arguments.scenario,
                        overrides=yaml.safe_dump(overrides) if overrides else None)


def _EpisodeCommand(arguments: argparse.Namespace) -> int:
    from scrapsort.episode import RunEpisode  # Imported late: it loads Drake's systems.

    scenario = _EpisodeScenario(arguments)
    out_dir = pathlib.Path(arguments.out) if arguments.out else pathlib.Path(
        "runs", f"episode_seed{scenario.random_seed}")
    summary = RunEpisode(scenario, out_dir, record_replay=not arguments.no_replay)
    print(json.dumps(summary.__dict__, indent=2))
    print(f"run folder: {out_dir}", file=sys.stderr)
    return 0


def _TraceCommand(arguments: argparse.Namespace) -> int:
    from scrapsort.trace import TRACE_FILE, CampaignSource, TraceAction, TraceSource

    if arguments.campaign:
        if arguments.seed is None:
            raise UserInputError("--campaign needs --seed: which of its episodes to trace")
        if arguments.set or arguments.pieces is not None or arguments.policy:
            raise UserInputError("--campaign takes the scenario from campaign.json: "
                                 "no --set, --pieces or --policy")
        source = CampaignSource(pathlib.Path(arguments.campaign), arguments.seed,
                                arguments.action)
    else:
        source = TraceSource(scenario=_EpisodeScenario(arguments), campaign_record=None)
    out_dir = pathlib.Path(arguments.out)
    result = TraceAction(source, arguments.action, out_dir)
    record = result["record"]
    print(f"action {arguments.action}: {record['action_type']} -> {record['outcome']}; "
          f"{result['rows']} rows in {out_dir / TRACE_FILE}")
    if result["campaign_record_equal"] is False:
        print("the re-run's record of the action differs from the campaign's (another "
              "install, or a version whose records or labels differ): the trace is of the "
              "re-run", file=sys.stderr)
    return 0


def _DatasetCommand(arguments: argparse.Namespace) -> int:
    from tqdm import tqdm

    from perception.datasets.generate import GenerateDataset

    scenario = LoadScenario(name_or_file=arguments.scenario, overrides=arguments.set)
    images = arguments.images if arguments.images is not None else scenario.dataset.images
    if images < 1:
        raise UserInputError(f"--images must be at least 1, got {images}")
    bar = tqdm(total=images, desc="images", unit="img", file=sys.stderr)

    def Progress(done: int, total: int) -> None:
        bar.n = done
        bar.refresh()

    try:
        summary = GenerateDataset(scenario, scenario_name=arguments.scenario, images=images,
                                  seed=arguments.seed, out=pathlib.Path(arguments.out),
                                  progress=Progress)
    finally:
        bar.close()
    print(json.dumps({"out": str(summary.out), "images": summary.images,
                      "generated_now": summary.images_generated_now,
                      "instances": summary.instances, "complete": summary.complete}, indent=2))
    return 0


def _EvaluateCommand(arguments: argparse.Namespace) -> int:
    from perception.evaluation.run import RunEvaluation

    report = RunEvaluation(
        model=arguments.model,
        dataset=pathlib.Path(arguments.dataset),
        train_dataset=pathlib.Path(arguments.train) if arguments.train else None,
        out=pathlib.Path(arguments.out) if arguments.out else None,
        load_model=pathlib.Path(arguments.load_model) if arguments.load_model else None,
        aluminium_check=(pathlib.Path(arguments.aluminium_check)
                         if arguments.aluminium_check else None),
        close_look=pathlib.Path(arguments.close_look) if arguments.close_look else None,
    )
    print(report.markdown)
    return 0


def _FitAluminiumCheckCommand(arguments: argparse.Namespace) -> int:
    from perception.datasets.coco import LoadCocoSplit, MergeSplits
    from perception.maskrcnn.aluminium_check import FitAluminiumCheck, SaveAluminiumCheck
    from perception.maskrcnn.predictor import CheckpointPath, MaskRcnnPredictor

    folders = [pathlib.Path(folder) for folder in arguments.dataset]
    if len(set(folders)) != len(folders):
        raise UserInputError("--dataset names the same folder twice")
    splits = [LoadCocoSplit(folder, arguments.split) for folder in folders]
    if any(split.classes != splits[0].classes for split in splits):
        raise UserInputError("the --dataset folders have different classes")
    checkpoint = CheckpointPath(arguments.load_model)
    predictor = MaskRcnnPredictor.Load(checkpoint, expected_classes=tuple(splits[0].classes))
    check = FitAluminiumCheck(predictor, MergeSplits(splits), checkpoint)
    SaveAluminiumCheck(check, pathlib.Path(arguments.out))
    print(json.dumps({"out": arguments.out, "max_saturation": check.max_saturation,
                      "min_value": check.min_value, "min_fraction": check.min_fraction,
                      **check.fit}, indent=2))
    return 0


def _TrainCloseLookCommand(arguments: argparse.Namespace) -> int:
    from perception.maskrcnn.close_look import TrainCloseLook
    from perception.maskrcnn.predictor import CheckpointPath

    status = TrainCloseLook(datasets=[pathlib.Path(folder) for folder in arguments.dataset],
                            checkpoint=CheckpointPath(arguments.load_model),
                            config_name=arguments.config, out=pathlib.Path(arguments.out),
                            epochs=arguments.epochs, seed=arguments.seed,
                            threads=arguments.threads)
    print(json.dumps(status, indent=2))
    return 0


def _TrainMaskRcnnCommand(arguments: argparse.Namespace) -> int:
    from perception.maskrcnn.train import TrainMaskRcnn

    status = TrainMaskRcnn(dataset=[pathlib.Path(folder) for folder in arguments.dataset],
                           config_name=arguments.config,
                           out=pathlib.Path(arguments.out), epochs=arguments.epochs,
                           seed=arguments.seed, threads=arguments.threads,
                           init=arguments.init and pathlib.Path(arguments.init))
    print(json.dumps(status, indent=2))
    return 0


def _TrainGnCommand(arguments: argparse.Namespace) -> int:
    from planning.gn.train import TrainGraspNetwork, TrainingConfigFromYaml

    status = TrainGraspNetwork(scenario_name=arguments.scenario, config_name=arguments.config,
                               out=pathlib.Path(arguments.out), grasps=arguments.grasps,
                               seed=arguments.seed, threads=arguments.threads,
                               overrides=arguments.set,
                               training=TrainingConfigFromYaml(arguments.training),
                               init=arguments.init and pathlib.Path(arguments.init))
    print(json.dumps(status, indent=2))
    return 0


def _CampaignCommand(arguments: argparse.Namespace) -> int:
    from scrapsort.campaign import ParseSeeds, RunCampaign

    seeds = ParseSeeds(arguments.seeds, arguments.episodes)
    if arguments.workers is not None and arguments.workers < 1:
        raise UserInputError(f"--workers must be at least 1, got {arguments.workers}")
    results = RunCampaign(scenario=arguments.scenario, seeds=seeds, policy=arguments.policy,
                          workers=arguments.workers, out=pathlib.Path(arguments.out),
                          overrides=arguments.set, record_replay=not arguments.no_replay,
                          ray_address=arguments.ray)
    done = sum(1 for r in results if r.status == "done")
    print(json.dumps({"out": arguments.out, "episodes": len(results), "done": done,
                      "failed": [r.seed for r in results if r.status == "failed"]}, indent=2))
    return 0


def _AnalyzeCommand(arguments: argparse.Namespace) -> int:
    from scrapsort.analysis import Analyze
    from scrapsort.report import WriteReport

    directories = [pathlib.Path(arguments.campaign)]
    if arguments.compare:
        directories.append(pathlib.Path(arguments.compare))
    analyses = [Analyze(directory) for directory in directories]
    labels = [f"{d.name} ({a['policy'] or 'scenario policy'})" for a, d in
              zip(analyses, directories, strict=True)]
    out = pathlib.Path(arguments.out) if arguments.out else directories[0] / "report"
    path = WriteReport(analyses, labels, directories, out)
    print(json.dumps({label: {k: a[k] for k in ("episodes_done", "pieces", "actions",
                                                "actions_per_piece", "grasp_success_rate",
                                                "confidence_auc", "ranking_auc",
                                                "purity_per_bin",
                                                "failure_causes")}
                      for label, a in zip(labels, analyses, strict=True)}, indent=2))
    print(f"report: {path}", file=sys.stderr)
    return 0


def _LabelCommand(arguments: argparse.Namespace) -> int:
    from scrapsort.labeling.server import IsLoopback, LabelingApp, MakeServer
    from scrapsort.labeling.store import LabelStore

    classes = tuple(arguments.classes.split(",")) if arguments.classes else None
    store = LabelStore(pathlib.Path(arguments.data), classes)
    app = LabelingApp(store, pathlib.Path(arguments.model) if arguments.model else None)
    if not IsLoopback(arguments.host):
        print(f"scrapsort: warning: listening on {arguments.host}, reachable beyond this "
              "machine; anyone who reaches it can read and change the labels", file=sys.stderr)
    try:
        server = MakeServer(app, arguments.host, arguments.port)
    except OSError as error:
        raise UserInputError(f"cannot listen on {arguments.host}:{arguments.port} "
                             f"({error.strerror})") from None
    host, port = server.server_address[:2]
    print(f"scrapsort label: serving {store.data_dir} at http://{host}:{port}/ "
          "(Ctrl+C stops)", flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()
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
    episode.add_argument("--policy", help="policy: gn, heuristic, oracle or scripted (default: "
                         "the scenario's; the default scenario's is gn)")
    episode.add_argument("--out", help="run folder (default: runs/episode_seed<N>)")
    episode.add_argument("--set", help="extra YAML overrides of scenario fields, e.g. "
                                       "'{episode: {max_actions: 10}}'")
    episode.add_argument("--no-replay", action="store_true",
                         help="do not record replay.html (faster)")
    episode.set_defaults(handler=_EpisodeCommand)

    trace = commands.add_parser(
        "trace", help="re-run an episode to the end of one action, logging the pieces at the "
                      "pads at every step (trace.csv)")
    trace.add_argument("--campaign", help="a campaign folder: trace its episode of --seed "
                                          "(scenario, overrides and policy from campaign.json)")
    trace.add_argument("--scenario", default=DEFAULT_SCENARIO_NAME,
                       help="without --campaign: the scenario, as for episode")
    trace.add_argument("--seed", type=int, help="random seed of the episode")
    trace.add_argument("--pieces", type=int, help="without --campaign: number of pieces")
    trace.add_argument("--policy", help="without --campaign: the policy")
    trace.add_argument("--set", help="without --campaign: extra YAML overrides")
    trace.add_argument("--action", type=int, required=True,
                       help="the action to trace: its record's index in episode.jsonl "
                            "(0 for the first)")
    trace.add_argument("--out", required=True, help="folder for trace.csv, trace.json and "
                                                    "the re-run's records")
    trace.set_defaults(handler=_TraceCommand)

    dataset = commands.add_parser(
        "dataset", help="render a labeled image dataset (COCO) of settled scrap; resumable")
    dataset.add_argument("--scenario", required=True,
                         help="dataset preset or scenario: cu-cual, cu-cual-new-batch, "
                              "al-cu-brass-lighting, stator, or a YAML file")
    dataset.add_argument("--images", type=int,
                         help="number of images (default: the preset's)")
    dataset.add_argument("--seed", type=int, default=0, help="dataset seed (default: 0)")
    dataset.add_argument("--out", required=True, help="dataset folder (resumed if it exists)")
    dataset.add_argument("--set", help="extra YAML overrides of scenario fields")
    dataset.set_defaults(handler=_DatasetCommand)

    evaluate = commands.add_parser(
        "evaluate", help="fit a classifier on a dataset's train split, score its test split")
    evaluate.add_argument("--model", required=True,
                          help="color, svm-hsv, svm-rgb or maskrcnn")
    evaluate.add_argument("--dataset", required=True, help="dataset whose test split is scored")
    evaluate.add_argument("--train", help="dataset whose train split fits the model "
                                          "(default: --dataset)")
    evaluate.add_argument("--load-model", help="a saved model file instead of fitting one "
                                               "(maskrcnn: a checkpoint; default: the shipped one)")
    evaluate.add_argument("--aluminium-check", help="maskrcnn: a fitted aluminium check "
                                                    "(fit-aluminium-check) for the Cu calls, "
                                                    "or 'shipped'")
    evaluate.add_argument("--close-look", help="maskrcnn: a close look (train-close-look) "
                                               "that classifies each detection again, or "
                                               "'shipped'")
    evaluate.add_argument("--out", help="report folder (JSON, Markdown and the fitted model)")
    evaluate.set_defaults(handler=_EvaluateCommand)

    fit_check = commands.add_parser(
        "fit-aluminium-check", help="fit the check of Mask R-CNN's Cu calls for aluminium-"
                                    "coloured pixels on labelled images")
    fit_check.add_argument("--dataset", required=True, action="append",
                           help="a Cu/CuAl dataset folder; repeat it for several")
    fit_check.add_argument("--split", default="train", choices=("train", "test"),
                           help="the split to fit on (default: train)")
    fit_check.add_argument("--load-model", default="shipped",
                           help="the Mask R-CNN checkpoint (default: the shipped one)")
    fit_check.add_argument("--out", required=True, help="the check's JSON file")
    fit_check.set_defaults(handler=_FitAluminiumCheckCommand)

    close_look = commands.add_parser(
        "train-close-look", help="train the close look of a Mask R-CNN checkpoint: a small "
                                 "CNN that classifies each of its detections again from the "
                                 "camera frame's pixels")
    close_look.add_argument("--dataset", required=True, action="append",
                            help="a dataset folder of the network's classes; repeat it for "
                                 "several")
    close_look.add_argument("--load-model", default="shipped",
                            help="the Mask R-CNN checkpoint (default: the shipped one)")
    close_look.add_argument("--config", default="default", help="default or tiny")
    close_look.add_argument("--out", required=True, help="run folder (best.pt, curve.csv)")
    close_look.add_argument("--epochs", type=int, help="epochs (default: the config's)")
    close_look.add_argument("--seed", type=int, default=0, help="seed of weights and batches")
    close_look.add_argument("--threads", type=int, help="CPU threads (default: all)")
    close_look.set_defaults(handler=_TrainCloseLookCommand)

    train = commands.add_parser(
        "train-maskrcnn", help="train Mask R-CNN on a dataset, from scratch or from --init "
                               "(resumes a run)")
    train.add_argument("--dataset", required=True, action="append",
                       help="a scrapsort dataset folder; repeat it to train on several with "
                            "the same classes")
    train.add_argument("--config", default="default", help="default, paper or tiny")
    train.add_argument("--out", required=True, help="run folder (checkpoints, curve)")
    train.add_argument("--epochs", type=int, help="epochs (default: the config's)")
    train.add_argument("--seed", type=int, default=0, help="seed of weights and batches")
    train.add_argument("--threads", type=int, help="CPU threads (default: all)")
    train.add_argument("--init", help="Mask R-CNN checkpoint (same config and classes) to "
                                      "start from instead of untrained weights (a fine-tune)")
    train.set_defaults(handler=_TrainMaskRcnnCommand)

    train_gn = commands.add_parser(
        "train-gn", help="train the Grasp Network by self-supervised simulated grasps "
                         "(floating gripper; resumes a run)")
    train_gn.add_argument("--scenario", default=DEFAULT_SCENARIO_NAME,
                          help="scenario name or YAML file: its scrap, tray and bins "
                               "(default: %(default)s)")
    train_gn.add_argument("--config", default="default", help="default, tiny or paper")
    train_gn.add_argument("--out", required=True,
                          help="run folder (checkpoints, curve.csv, curve.png)")
    train_gn.add_argument("--grasps", type=int, required=True, help="grasp attempts in all")
    train_gn.add_argument("--seed", type=int, default=0,
                          help="seed of the weights, scenes and exploration (default: 0)")
    train_gn.add_argument("--threads", type=int, help="CPU threads of torch (default: all)")
    train_gn.add_argument("--set", help="extra YAML overrides of scenario fields")
    train_gn.add_argument("--training",
                          help="YAML overrides of the training schedule (GraspTrainingConfig "
                               "in planning/gn/train.py), e.g. \"{trials: {pieces_per_scene: "
                               "[4, 16], pile_probability: 0.9}}\"")
    train_gn.add_argument("--init", help="Grasp Network checkpoint (same config and classes) "
                                         "whose weights a new run starts from")
    train_gn.set_defaults(handler=_TrainGnCommand)

    campaign = commands.add_parser(
        "campaign", help="run many seeded episodes in parallel processes (resumable)")
    campaign.add_argument("--scenario", default=DEFAULT_SCENARIO_NAME,
                          help="scenario name or YAML file (default: %(default)s)")
    campaign.add_argument("--episodes", type=int, help="number of episodes (the first N seeds)")
    campaign.add_argument("--seeds", help="seed range A:B (A .. B-1; default 0:N)")
    campaign.add_argument("--policy", help="policy of every episode (default: the scenario's)")
    campaign.add_argument("--workers", type=int,
                          help="parallel worker processes (default: one per CPU core)")
    campaign.add_argument("--out", required=True, help="campaign folder (resumed if it exists)")
    campaign.add_argument("--set", help="extra YAML overrides of scenario fields")
    campaign.add_argument("--no-replay", action="store_true", help="do not record replays")
    campaign.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                          help="run on Ray: a local Ray without ADDRESS, else that cluster")
    campaign.set_defaults(handler=_CampaignCommand)

    analyze = commands.add_parser(
        "analyze", help="aggregate a campaign into figures, plots and index.html")
    analyze.add_argument("campaign", help="campaign folder")
    analyze.add_argument("--compare", help="a second campaign folder to compare against")
    analyze.add_argument("--out", help="report folder (default: CAMPAIGN/report)")
    analyze.set_defaults(handler=_AnalyzeCommand)

    label = commands.add_parser(
        "label", help="the labeling and training web UI on a folder of images")
    label.add_argument("--data", required=True,
                       help="data folder: a scrapsort dataset, or a folder of images")
    label.add_argument("--host", default="127.0.0.1",
                       help="address to listen on (default 127.0.0.1: this machine only)")
    label.add_argument("--port", type=int, default=8765, help="port (0 picks a free one)")
    label.add_argument("--classes", help="comma-separated class names for a new folder "
                                         "(default: the dataset's, else Cu,CuAl)")
    label.add_argument("--model", help="a model to auto-label with: a saved colour model "
                                       "(.model.json) or a Mask R-CNN checkpoint (.pt)")
    label.set_defaults(handler=_LabelCommand)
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
