"""What a worker process does with one job. Workers compute; only the coordinator writes."""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

from tram.contract.agents import agent_kinds
from tram.contract.envs import env_kinds
from tram.contract.rollout import evaluate
from tram.errors import TramError
from tram.store.artifacts import (  # noqa: F401 (file_sha256: the workers' name for it)
    artifact_bytes,
    file_sha256,
    remove_artifact,
    replace_artifact,
)


def single_thread() -> None:
    """One thread per process: threads oversubscribe a 2-core machine badly."""
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS"):
        os.environ[var] = "1"
    torch = sys.modules.get("torch")  # importing torch costs seconds: only if already loaded
    if torch is not None:
        torch.set_num_threads(1)


#: The suffix of a checkpoint a kind writes as one file at exactly the path it is handed
#: (torch.save): `<key>.pt`, as every checkpoint was named before artifacts had other shapes.
DEFAULT_SUFFIX = ".pt"


def verify_checkpoints(paths: dict[str, str | None], sha256s: dict[str, str]) -> None:
    """Every checkpoint a job loads must be the file (or directory) its run recorded: a
    swapped or damaged one fails the job with both hashes named, instead of being used
    silently."""
    for role, path in paths.items():
        want = sha256s.get(role)
        if path is None or want is None or not Path(path).exists():
            continue  # a missing file is the job's own, clearer error
        got = file_sha256(Path(path))
        if got != want:
            run = Path(path).name.split(".")[0][:12]  # named <run key><suffix>
            raise TramError(
                f"checkpoint {path} ({role}) is not the file run {run} recorded: "
                f"sha256 {got} on disk, {want} recorded",
                f"restore the file that run wrote, or `tram forget --key {run} --yes` and "
                "sweep again to retrain it",
            )


def staged_name(key: str, attempt: str | None, suffix: str = DEFAULT_SUFFIX) -> str:
    """An attempt's own checkpoint: the coordinator moves it to `<key><suffix>` only while it
    records the result under the job's lease, so an attempt whose lease was taken over never
    replaces the file the new owner recorded."""
    return f"{key}{suffix}" if attempt is None else f"{key}.{attempt}{suffix}"


def partial_path(root: Path, key: str, attempt: str | None) -> Path:
    """The path a training is handed to write its checkpoint at (a file there, there plus a
    suffix, or a directory); leftovers of an earlier try of the same attempt go first."""
    partial = root / (staged_name(key, attempt, "") + ".partial")
    for old in root.glob(partial.name + "*"):
        remove_artifact(old)
    return partial


def take_checkpoint(kind: str, partial: Path, written, key: str, attempt: str | None) -> Path:
    """Move what a training wrote from `partial` to the attempt's staged name, keeping its
    suffix: a file at `partial` itself gets DEFAULT_SUFFIX, `partial` plus a suffix keeps it
    (`np.savez`: `.npz`), a directory at `partial` gets none. Returns the staged path."""
    written = Path(written)
    suffix = written.name[len(partial.name) :]
    mine = written.parent == partial.parent and written.name.startswith(partial.name)
    if not mine or (suffix and (not suffix.startswith(".") or len(suffix) < 2)):
        raise TramError(
            f"agent kind '{kind}' reports checkpoint {written}, which is neither the path it "
            f"was handed ({partial}) nor that path plus a suffix such as .npz",
            "write the checkpoint at checkpoint_path (or there plus a suffix) and report it "
            "as TrainOutput.checkpoint",
        )
    if not (written.exists() or written.is_symlink()):
        raise TramError(
            f"agent kind '{kind}' reports checkpoint {written}, which it did not write",
            "write the checkpoint before returning TrainOutput",
        )
    if not suffix and not written.is_dir():
        suffix = DEFAULT_SUFFIX
    staged = partial.parent / staged_name(key, attempt, suffix)
    replace_artifact(written, staged)  # atomic for a file: whole or absent
    return staged


def _snapshot_kwargs(kind, root: Path, key: str, snapshot_every: int) -> dict:
    """Where a resumable kind keeps the state it resumes from after a kill."""
    if not kind.resumable or snapshot_every <= 0:
        return {}
    return {"snapshot_path": root / f"{key}.resume.pt", "snapshot_every": snapshot_every}


def _sources_kwargs(config: dict[str, Any], sources: dict[str, list] | None) -> dict:
    """sources={role: [Path, ...]} for a training with train_from (its checkpoints checked
    present), else nothing: a kind without train_from keeps its signature."""
    wanted = config.get("train_from") or {}
    if not wanted:
        return {}
    sources = sources or {}
    out: dict[str, list[Path]] = {}
    for role, keys in wanted.items():
        paths = list(sources.get(role) or [])
        if len(paths) != len(keys):
            raise TramError(
                f"training needs {len(keys)} source checkpoint(s) for role {role!r}, "
                f"got {len(paths)}",
                "run it through `tram sweep`, which hands it its sources' checkpoints",
            )
        for dep, p in zip(keys, paths, strict=True):
            if p is None or not Path(p).exists():
                raise TramError(
                    f"checkpoint of source run {dep[:12]} ({role}) is missing ({p})",
                    "rerun the sweep with --retry-failed after restoring it, or "
                    f"`tram forget --key {dep[:12]} --yes` and sweep again to retrain it",
                )
        out[role] = [Path(p) for p in paths]
    return {"sources": out}


def run_train(
    config: dict[str, Any],
    key: str,
    artifact_root: str | Path,
    on_progress=None,
    snapshot_every: int = 0,
    attempt: str | None = None,
    sources: dict[str, list] | None = None,
) -> dict:
    """Train; the checkpoint goes to `<artifact_root>/<key><suffix>` (a file or directory: see
    `take_checkpoint`), recorded relative to the root (with `attempt`, to the attempt's own
    name first: `staged_name`). A training with train_from gets `sources` (role -> the source
    runs' checkpoint paths, in its config's order).

    A resumable kind saves its state every `snapshot_every` env steps to `<key>.resume.pt` and
    goes on from there when the job is run again after a kill; the file goes when the job ends.
    """
    agent, env = config["agent"], config["env"]
    kind = agent_kinds()[agent["kind"]]
    root = Path(artifact_root)
    root.mkdir(parents=True, exist_ok=True)
    extra = _sources_kwargs(config, sources)
    partial = partial_path(root, key, attempt)
    snap = _snapshot_kwargs(kind, root, key, snapshot_every)
    out = kind.train(
        agent["params"],
        agent["train"],
        env=env_kinds()[env["kind"]],
        env_params=env["params"],
        seed=config["seed"],
        total_env_steps=config["total_env_steps"],
        checkpoint_path=partial,
        on_progress=on_progress,
        **snap,
        **extra,
    )
    staged = take_checkpoint(kind.name, partial, out.checkpoint, key, attempt)
    if snap:
        snap["snapshot_path"].unlink(missing_ok=True)
    return _train_result(out, staged, key, attempt)


def run_train_group(
    configs: list[dict[str, Any]],
    keys: list[str],
    artifact_root: str | Path,
    on_progress=None,
    snapshot_every: int = 0,
    attempt: str | None = None,
) -> dict[str, dict]:
    """Train runs that differ only in seed in one execution (the kind's `train_group`): one
    learner over a member axis. Returns each run's result, as run_train would."""
    first = configs[0]
    agent, env = first["agent"], first["env"]
    kind = agent_kinds()[agent["kind"]]
    root = Path(artifact_root)
    root.mkdir(parents=True, exist_ok=True)
    partials = [partial_path(root, k, attempt) for k in keys]
    # A group resumes only as the same group: its snapshot is named after its first member
    # and records every member's seed.
    snap = _snapshot_kwargs(kind, root, keys[0], snapshot_every)
    outs = kind.train_group(
        agent["params"],
        agent["train"],
        env=env_kinds()[env["kind"]],
        env_params=env["params"],
        seeds=[c["seed"] for c in configs],
        total_env_steps=first["total_env_steps"],
        checkpoint_paths=partials,
        on_progress=on_progress,
        **snap,
    )
    results = {}
    for key, partial, out in zip(keys, partials, outs, strict=True):
        staged = take_checkpoint(kind.name, partial, out.checkpoint, key, attempt)
        results[key] = _train_result(out, staged, key, attempt)
        # Provenance: trained beside len(keys) - 1 other seeds (equal up to float roundoff).
        results[key]["summary"]["seed_group"] = len(keys)
    if snap:
        snap["snapshot_path"].unlink(missing_ok=True)
    return results


def _train_result(out, staged: Path, key: str, attempt: str | None) -> dict:
    suffix = staged.name[len(staged_name(key, attempt, "")) :]
    ck = {"path": f"{key}{suffix}", "sha256": file_sha256(staged), "bytes": artifact_bytes(staged)}
    if staged.name != ck["path"]:
        ck["staged"] = staged.name  # moved into place when the result is recorded
    return {
        "wall_time_s": out.wall_time_s,
        "metrics": out.metrics,
        "checkpoints": [ck],
        "summary": {
            "env_steps": out.env_steps,
            "grad_steps": out.grad_steps,
            "train_time_s": out.wall_time_s,
            "metric_unit": out.metric_unit,
            **out.summary,
        },
    }


def run_eval(
    config: dict[str, Any], checkpoint: str | None, eval_batch: int, on_progress=None
) -> dict:
    """Evaluate one agent on fixed episodes. The result's `episodes` carry, per episode, the
    outcome label and success flag from the env kind's OutcomeSpec and, under `values`, every
    extra per-episode value the env kind or agent kind declares ({name: [float per episode]})."""
    agent_cfg, env = config["agent"], config["env"]
    kind = agent_kinds()[agent_cfg["kind"]]
    env_kind = env_kinds()[env["kind"]]
    observation = kind.observation(agent_cfg["params"])
    missing = checkpoint is None or not Path(checkpoint).exists()
    if config.get("weights") is not None and missing:
        raise TramError(
            f"checkpoint of run {config['weights'][:12]} is missing ({checkpoint})",
            "rerun the sweep with --retry-failed after "
            "restoring results/checkpoints, or delete that train run",
        )
    params = env["params"]
    if config.get("eval_overrides"):  # e.g. {"ood_speed": 15.0}: evaluation-time only
        params = env_kind.apply_overrides(params, config["eval_overrides"])
    layout = env_kind.layout(params, observation)
    seed = config["episode_seed"]
    agent = kind.build(
        agent_cfg["params"],
        layout,
        checkpoint,
        config.get("thresholds", {}),
        env=env_kind,
        env_params=params,
        episode_seed=seed,
    )
    res = evaluate(
        agent,
        lambda n: env_kind.make_vec(params, n, seed, observation),
        n_episodes=config["episodes"],
        batch_size=eval_batch,
        on_progress=on_progress,
    )
    names = env_kind.outcomes.label(res.outcome)
    declared = set(env_kind.episode_values) | set(kind.episode_values)
    undeclared = sorted(set(res.values) - declared)
    if undeclared:
        raise ValueError(
            f"episode values {undeclared} are declared by neither env kind "
            f"'{env_kind.name}' nor agent kind '{kind.name}'"
        )
    # Agents with a belief report its quality (e.g. intention Brier score by time since first
    # observation); they go to the metrics table beside the outcomes.
    metrics = agent.metrics() if hasattr(agent, "metrics") else []
    counts = {n: names.count(n) for n in sorted(set(names))}
    return {
        "wall_time_s": res.wall_time_s,
        "episodes": {
            "seed": seed,
            "index": res.index.tolist(),
            "outcome": names,
            "success": env_kind.outcomes.is_success(names),
            "return": res.episode_return.tolist(),
            "steps": res.steps.tolist(),
            "time": res.time.tolist(),
            "values": {k: v.tolist() for k, v in sorted(res.values.items())},
        },
        "metrics": [(int(st), str(n), float(v)) for st, n, v in metrics],
        "summary": {
            "episodes": len(res),
            "outcomes": counts,
            "env_steps": res.env_steps,
            "env_steps_per_s": res.env_steps / max(res.wall_time_s, 1e-9),
            # what evaluation-time rules resolved to (rpf: c_v_safe = "auto")
            **(
                {"resolved_thresholds": agent.resolved_thresholds}
                if getattr(agent, "resolved_thresholds", None)
                else {}
            ),
        },
    }
