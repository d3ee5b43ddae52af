"""Touches chosen online: play a policy's episode on each object of a dataset and write the
touches it chose as a dataset of the same schema (``tactbench eval --policy``).

The written dataset keeps the source's settings and adds the root attribute ``active``
(policy, touches, seed, perception, the source's fingerprint), so a run can be re-evaluated
offline and reproduced; each episode's facts (candidates, requests, rejections, seconds spent
choosing and simulating) go beside it as ``<name>.episodes.json``. Interrupted runs resume:
objects already written are kept.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tactbench.active.env import ActiveTouchEnv
from tactbench.active.objects import ActiveObject
from tactbench.active.policy import load_policy, policy_class, run_episode
from tactbench.dataset import DatasetWriter, ObjectRecord, open_dataset
from tactbench.dataset.schema import RESERVED_ROOT_ATTRS
from tactbench.errors import TactbenchError
from tactbench.executor import ExecutorConfig, TaskLost, run_tasks
from tactbench.outputs import atomic_write
from tactbench.pipeline import GenerateConfig


@dataclass(frozen=True)
class EpisodeTask:
    """One object's episode: everything a worker needs (no shared file)."""

    obj: ActiveObject
    scale: float
    generator: dict[str, Any]
    policy: str
    touches: int
    seed: int
    perception: str


def episodes_path(touches_out: Path) -> Path:
    """The JSON of episode facts beside a touches dataset."""
    return touches_out.with_name(touches_out.stem + ".episodes.json")


def play(task: EpisodeTask) -> tuple[ObjectRecord, dict[str, Any]]:
    """Play one episode and return the object's record (its mesh, the chosen touches) and the
    episode's facts."""
    config = GenerateConfig.from_dict(task.generator)
    env = ActiveTouchEnv(objects=[task.obj], touches=task.touches, config=config,
                         perception="oracle" if task.perception == "oracle" else "image")
    policy = load_policy(task.policy, truth=task.obj.mesh(task.scale))
    episode = run_episode(env, policy, task.obj.object_id, task.seed)
    o = task.obj
    warnings = list(o.warnings)
    if len(episode.touches) < task.touches:
        warnings.append(f"only {len(episode.touches)} of {task.touches} requested touches were "
                        f"valid ({len(episode.requests)} requests)")
    record = ObjectRecord(object_id=o.object_id, category=o.category, prompt=o.prompt,
                          source=o.source, seed=o.seed, up=o.up, scale=task.scale,
                          vertices=o.vertices, faces=o.faces, touches=episode.touches,
                          warnings=tuple(warnings))
    return record, {**episode.summary(), "policy": task.policy}


def collect_touches(data: str | Path, policy: str, touches: int, out: Path, seed: int = 0,
                    objects: list[str] | None = None, perception: str = "oracle",
                    executor: ExecutorConfig | None = None, show_progress: bool = True,
                    fingerprint: str = "") -> dict[str, dict[str, Any]]:
    """Write the touches ``policy`` chooses on each object of ``data`` to the dataset ``out``
    (resumable); returns the episode facts by object id (this run's and earlier ones')."""
    from tqdm import tqdm

    policy_class(policy)  # an unknown or broken policy stops here
    with open_dataset(data) as ds:
        attrs = {k: v for k, v in ds.attrs.items()
                 if k not in ("created", "tactbench_version", *RESERVED_ROOT_ATTRS)}
        ids = [i for i in ds.object_ids if not objects or i in objects]
    if "generator" not in attrs:
        raise TactbenchError(f"{data} has no generate settings (it was not made by `tactbench "
                             "generate`); active touch needs them to simulate new touches")
    attrs["active"] = {"policy": policy, "touches": int(touches), "seed": int(seed),
                       "perception": perception, "source_fingerprint": fingerprint}
    facts_path = episodes_path(out)
    facts: dict[str, dict[str, Any]] = {}
    if facts_path.exists():
        facts = json.loads(facts_path.read_text(encoding="utf-8"))
    with DatasetWriter(out, attrs, order=ids) as writer:
        todo = [i for i in ids if i not in writer.done_ids()]
        with open_dataset(data) as ds:  # the meshes of the objects still to touch
            records = [ds.read(i, 0) for i in todo]
        tasks = [EpisodeTask(ActiveObject.from_record(r), float(r.scale), attrs["generator"],
                             policy, int(touches), int(seed), perception) for r in records]
        bar = tqdm(total=len(tasks), desc=f"touch ({policy})", unit="object",
                   disable=not show_progress)

        def on_result(i: int, value: Any) -> None:
            if isinstance(value, TaskLost):
                raise TactbenchError(f"object {todo[i]}: {value.reason}; rerun to retry")
            record, summary = value
            writer.write(record)
            facts[record.object_id] = summary
            atomic_write(facts_path, json.dumps(facts, indent=1, sort_keys=True).encode())
            bar.update()

        run_tasks(play, tasks, executor or ExecutorConfig(), on_result)
        bar.close()
    return facts
