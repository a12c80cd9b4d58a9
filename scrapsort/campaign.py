"""``scrapsort campaign``: many seeded sort episodes in parallel, resumable, crash-tolerant.

Layout of a campaign folder::

    campaign.json            the arguments (a resumed campaign must be given the same ones)
    episodes/seed_NNNNNN/    one episode's run folder (episode.jsonl, summary.json, replay.html)
    episodes/seed_NNNNNN/error.json   instead of summary.json when the episode crashed

An episode is finished when its folder holds ``summary.json`` (written last and atomically by
the episode runner) or ``error.json``. Resuming skips finished episodes and re-runs only the
unfinished ones from scratch, so no episode is run twice to completion or lost. Workers are
separate processes that each build their own diagram; only the task (names, seeds, paths) and
plain results cross process boundaries. A worker whose campaign process is gone (killed, by
any signal) ends within a second, so that it does not go on writing into a folder that a
resumed campaign is running again.
"""

import concurrent.futures
import dataclasses
import json
import multiprocessing
import os
import pathlib
import shutil
import sys
import threading
import time
import traceback

from scrapsort.errors import UserInputError

CAMPAIGN_FILE_NAME = "campaign.json"
CAMPAIGN_FORMAT = "scrapsort-campaign"
SUMMARY_FILE_NAME = "summary.json"
ERROR_FILE_NAME = "error.json"


@dataclasses.dataclass(frozen=True)
class EpisodeTask:
    """Everything a worker needs to run one episode (plain values only)."""

    scenario: str
    overrides: str | None
    seed: int
    policy: str | None
    out_dir: str
    record_replay: bool


@dataclasses.dataclass(frozen=True)
class EpisodeResult:
    seed: int
    status: str  # "done" or "failed".
    out_dir: str
    wall_time_s: float
    error: str | None = None


def EpisodeFolder(campaign_dir: pathlib.Path, seed: int) -> pathlib.Path:
    return campaign_dir / "episodes" / f"seed_{seed:06d}"


def EpisodeStatus(folder: pathlib.Path) -> str | None:
    """"done", "failed", or None (not run, or interrupted)."""
    if (folder / SUMMARY_FILE_NAME).exists():
        return "done"
    if (folder / ERROR_FILE_NAME).exists():
        return "failed"
    return None


def RunEpisodeTask(task: EpisodeTask) -> EpisodeResult:
    """Runs one episode in this process; a crash becomes error.json, never an exception."""
    from scrapsort.episode import RunEpisode
    from scrapsort.scenario import LoadScenario

    out_dir = pathlib.Path(task.out_dir)
    started = time.perf_counter()
    try:
        overrides = MergedOverrides(task)
        scenario = LoadScenario(name_or_file=task.scenario, overrides=overrides)
        RunEpisode(scenario, out_dir, record_replay=task.record_replay, show_progress=False)
        return EpisodeResult(seed=task.seed, status="done", out_dir=task.out_dir,
                             wall_time_s=time.perf_counter() - started)
    except Exception as error:  # noqa: BLE001 - any crash is recorded, the campaign goes on.
        message = f"{type(error).__name__}: {error}".splitlines()[0]
        out_dir.mkdir(parents=True, exist_ok=True)
        record = {"seed": task.seed, "error": message, "traceback": traceback.format_exc()}
        temporary = out_dir / f".{ERROR_FILE_NAME}.partial"
        temporary.write_text(json.dumps(record, indent=2) + "\n")
        os.replace(temporary, out_dir / ERROR_FILE_NAME)
        return EpisodeResult(seed=task.seed, status="failed", out_dir=task.out_dir,
                             wall_time_s=time.perf_counter() - started, error=message)


def MergedOverrides(task: EpisodeTask) -> str:
    """The task's scenario overrides with its seed and policy merged in (YAML)."""
    import yaml

    merged = yaml.safe_load(task.overrides) if task.overrides else {}
    if not isinstance(merged, dict):
        raise UserInputError(f"overrides must be a YAML mapping: {task.overrides!r}")
    merged["random_seed"] = task.seed
    if task.policy is not None:
        merged["episode"] = {**merged.get("episode", {}), "policy": task.policy}
    return yaml.safe_dump(merged)


def ParseSeeds(seeds: str | None, episodes: int | None) -> list[int]:
    """Seeds from ``A:B`` (A to B-1) and/or an episode count (the first N of them)."""
    if seeds is None:
        if episodes is None or episodes < 1:
            raise UserInputError("give --episodes N (at least 1) or --seeds A:B")
        return list(range(episodes))
    try:
        first, last = (int(part) for part in seeds.split(":"))
    except ValueError:
        raise UserInputError(f"--seeds must be A:B with integers A < B, got {seeds!r}") from None
    if not 0 <= first < last:
        raise UserInputError(f"--seeds must be A:B with 0 <= A < B, got {seeds!r}")
    chosen = list(range(first, last))
    if episodes is not None:
        if not 1 <= episodes <= len(chosen):
            raise UserInputError(f"--episodes {episodes} does not fit in --seeds {seeds} "
                                 f"({len(chosen)} seeds)")
        chosen = chosen[:episodes]
    return chosen


def ReadCampaignDescription(campaign_dir: pathlib.Path) -> dict:
    """campaign.json of a campaign folder (scenario, overrides, seeds, policy, replay)."""
    campaign_dir = pathlib.Path(campaign_dir)
    path = campaign_dir / CAMPAIGN_FILE_NAME
    if not path.is_file():
        raise UserInputError(f"{campaign_dir}: no {CAMPAIGN_FILE_NAME} (not a campaign folder)")
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise UserInputError(f"{path}: corrupt campaign file ({error})") from None


def _CheckOrWriteCampaignFile(campaign_dir: pathlib.Path, description: dict) -> None:
    path = campaign_dir / CAMPAIGN_FILE_NAME
    if path.exists():
        try:
            existing = json.loads(path.read_text())
        except json.JSONDecodeError:
            raise UserInputError(f"{path}: corrupt campaign file") from None
        if existing != description:
            raise UserInputError(
                f"{campaign_dir} holds a campaign with other arguments ({existing.get('scenario')}"
                f", seeds {existing.get('seeds', [])[:1]}..., policy {existing.get('policy')}); "
                "choose another --out")
        return
    if campaign_dir.exists() and any(campaign_dir.iterdir()):
        raise UserInputError(f"{campaign_dir} exists and is not a campaign; choose another --out")
    campaign_dir.mkdir(parents=True, exist_ok=True)
    temporary = campaign_dir / f".{CAMPAIGN_FILE_NAME}.partial"
    temporary.write_text(json.dumps(description, indent=2) + "\n")
    os.replace(temporary, path)


def RunCampaign(
    *,
    scenario: str,
    seeds: list[int],
    policy: str | None,
    workers: int | None,
    out: pathlib.Path,
    overrides: str | None = None,
    record_replay: bool = True,
    ray_address: str | None = None,
    progress: bool = True,
) -> list[EpisodeResult]:
    """Runs (or resumes) the campaign; returns one result per seed, in seed order.

    Args:
        ray_address: None for a local process pool; "local" for a local Ray; else the address
            of a Ray cluster.
    """
    from scrapsort.scenario import LoadScenario

    out = pathlib.Path(out)
    # Validate the scenario once here, so a typo fails before any worker starts.
    LoadScenario(name_or_file=scenario, overrides=overrides)
    description = {"format": CAMPAIGN_FORMAT, "scenario": scenario, "overrides": overrides,
                   "seeds": seeds, "policy": policy, "record_replay": record_replay}
    _CheckOrWriteCampaignFile(out, description)
    pending = []
    for seed in seeds:
        folder = EpisodeFolder(out, seed)
        if EpisodeStatus(folder) is None:
            shutil.rmtree(folder, ignore_errors=True)  # Interrupted: start it over.
            pending.append(EpisodeTask(scenario=scenario, overrides=overrides, seed=seed,
                                       policy=policy, out_dir=str(folder),
                                       record_replay=record_replay))
    bar = _ProgressBar(len(seeds), len(seeds) - len(pending), progress)
    try:
        if ray_address is not None:
            _RunOnRay(pending, ray_address, bar)
        else:
            _RunOnPool(pending, workers or os.cpu_count() or 1, bar)
    finally:
        bar.close()
    return [CollectResult(out, seed) for seed in seeds]


def CollectResult(campaign_dir: pathlib.Path, seed: int) -> EpisodeResult:
    folder = EpisodeFolder(campaign_dir, seed)
    status = EpisodeStatus(folder)
    if status == "done":
        summary = json.loads((folder / SUMMARY_FILE_NAME).read_text())
        return EpisodeResult(seed=seed, status=status, out_dir=str(folder),
                             wall_time_s=summary["wall_time_s"])
    if status == "failed":
        error = json.loads((folder / ERROR_FILE_NAME).read_text())
        return EpisodeResult(seed=seed, status=status, out_dir=str(folder), wall_time_s=0.0,
                             error=error["error"])
    return EpisodeResult(seed=seed, status="not_run", out_dir=str(folder), wall_time_s=0.0)


def _ProgressBar(total: int, done: int, enabled: bool):
    from tqdm import tqdm

    bar = tqdm(total=total, initial=done, desc="episodes", unit="ep", file=sys.stderr,
               disable=not enabled)
    bar.set_postfix(failed=0)
    bar.failed = 0
    return bar


def _Report(bar, result: EpisodeResult) -> None:
    if result.status == "failed":
        bar.failed += 1
        bar.write(f"seed {result.seed}: failed: {result.error}", file=sys.stderr)
    else:
        bar.write(f"seed {result.seed}: done in {result.wall_time_s:.0f} s", file=sys.stderr)
    bar.update(1)
    bar.set_postfix(failed=bar.failed)


def _RunOnPool(tasks: list[EpisodeTask], workers: int, bar) -> None:
    if not tasks:
        return
    # "spawn": every worker starts a fresh interpreter and builds its own Drake diagram.
    context = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(max_workers=min(workers, len(tasks)),
                                                mp_context=context,
                                                initializer=_ExitWithParent,
                                                initargs=(os.getpid(),)) as pool:
        futures = [pool.submit(RunEpisodeTask, task) for task in tasks]
        for future in concurrent.futures.as_completed(futures):
            _Report(bar, future.result())


# How often a pool worker checks that its campaign process is still there, s.
PARENT_POLL_PERIOD = 0.5


def _ExitWithParent(parent_pid: int) -> None:
    """A pool worker's initializer: a daemon thread ends the worker at once when its parent,
    the campaign process ``parent_pid``, is gone (the worker is then re-parented). Without it
    a worker outlives a killed campaign by the rest of its episode, writing into the
    episode's folder while a resumed campaign starts that episode over."""

    def Watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(PARENT_POLL_PERIOD)
        os._exit(1)

    threading.Thread(target=Watch, name="exit-with-parent", daemon=True).start()


def _RunOnRay(tasks: list[EpisodeTask], address: str, bar) -> None:
    try:
        import ray
    except ImportError:
        raise UserInputError("--ray needs Ray: pip install -e '.[ray]'") from None
    if not tasks:
        return
    ray.init(address=None if address == "local" else address, include_dashboard=False,
             ignore_reinit_error=True, log_to_driver=False)
    try:
        remote = ray.remote(RunEpisodeTask)
        waiting = [remote.remote(task) for task in tasks]
        while waiting:
            finished, waiting = ray.wait(waiting, num_returns=1)
            _Report(bar, ray.get(finished[0]))
    finally:
        ray.shutdown()
