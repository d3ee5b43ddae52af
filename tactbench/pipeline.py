"""The simulation pipeline: object spec -> mesh -> contacts -> gel -> tactile images -> record.

This module wires the simulation stages together (shapes, contact, sensor, dataset); each stage
stays a plain function of the previous stage's output.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from tactbench.contact import ContactConfig, simulate_contacts
from tactbench.dataset import DatasetWriter, ObjectRecord, TouchSet
from tactbench.errors import TactbenchError
from tactbench.executor import ExecutorConfig, TaskLost, run_tasks
from tactbench.seeding import object_seed
from tactbench.sensor.calibration import CalibrationTable, load_calibration
from tactbench.sensor.deformation import DeformationConfig, calibrated_deformation, deform_gel
from tactbench.sensor.optics import OpticsConfig, no_contact_frame, render_tactile
from tactbench.sensor.presets import SENSORS, SensorSpec, get_sensor, sensor_from_dict
from tactbench.shapes import ObjectSpec, load_object_mesh


@dataclass(frozen=True)
class GenerateConfig:
    """Settings of ``tactbench generate``; defaults follow the paper's simulation.

    Attributes:
        sensor: sensor preset name, JSON sensor file or SensorSpec
            (``tactbench.sensor.presets``); ``generate`` replaces a file by its description, so
            that workers without the file (Ray) get it. A domed gel turns ``contact.dome`` on.
        calibration: ``"default"`` (shipped asset) or a path to a calibration ``.npz``.
        scale: metres per normalised unit (0.2: objects rescaled to 20 %, bbox diagonal 0.2 m).
        seed: global seed; each object's seed is derived from it and the object id.
        contact: contact sampling and pressing.
        deformation: gel deformation approximation (a calibration fitted to real presses
            scales its kernels by the scale it records, ``calibrated_deformation``).
        optics: example-based optical model.
    """

    sensor: str | SensorSpec = "gelsight-mini"
    calibration: str = "default"
    scale: float = 0.2
    seed: int = 0
    contact: ContactConfig = field(default_factory=ContactConfig)
    deformation: DeformationConfig = field(default_factory=DeformationConfig)
    optics: OpticsConfig = field(default_factory=OpticsConfig)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.scale) and 1e-3 <= self.scale <= 10.0):
            raise TactbenchError(
                f"scale {self.scale} m is outside 0.001-10 m; objects are normalised to a "
                "bounding-box diagonal of 1, so pass e.g. --scale 0.2 for 20 cm"
            )

    def to_dict(self) -> dict:
        """JSON-ready settings (stored in the dataset and compared on resume)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> GenerateConfig:
        """The settings a dataset stores (``to_dict``, root attribute ``generator``)."""
        def part(cls_: type, name: str) -> Any:
            given = dict(data.get(name, {}))
            unknown = sorted(set(given) - {f.name for f in fields(cls_)})
            if unknown:
                raise TactbenchError(f"the dataset's generate settings hold {name}.{unknown[0]}, "
                                     "which this tactbench does not know; use the version "
                                     "that made it, or generate the data again")
            return cls_(**{k: tuple(v) if isinstance(v, list) else v for k, v in given.items()})

        sensor = data.get("sensor", "gelsight-mini")
        return cls(
            sensor=sensor if isinstance(sensor, str) else sensor_from_dict(sensor),
            calibration=str(data.get("calibration", "default")),
            scale=float(data.get("scale", 0.2)),
            seed=int(data.get("seed", 0)),
            contact=part(ContactConfig, "contact"),
            deformation=part(DeformationConfig, "deformation"),
            optics=part(OpticsConfig, "optics"),
        )


def simulate_object(
    spec: ObjectSpec,
    config: GenerateConfig,
    calibration: CalibrationTable,
    progress: Callable[[int, int], None] | None = None,
) -> ObjectRecord:
    """Simulate the touches of one object and return its complete record."""
    sensor = get_sensor(config.sensor)
    mesh, warnings = load_object_mesh(spec)
    world = mesh.copy()
    world.apply_scale(config.scale)
    seed = object_seed(config.seed, spec.object_id)
    contacts = simulate_contacts(
        world, np.zeros(3), sensor, sensor_contact(config.contact, sensor), seed=seed,
        progress=progress,
    )
    if len(contacts.pose) == 0:
        raise TactbenchError(
            f"object {spec.object_id}: no valid touch among {contacts.n_candidates} candidates; "
            "check the mesh scale (--scale) or lower --min-contact"
        )
    warnings = list(warnings)
    if len(contacts.pose) < config.contact.touches:
        warnings.append(
            f"only {len(contacts.pose)} of {config.contact.touches} requested touches were valid"
        )
    gel, rgb = render_touches(contacts.height, contacts.press_depth, sensor, config, calibration,
                              seed)
    # Its own stream, so that the touches are those of a file without the frame (schema v1).
    frame = no_contact_frame(calibration, sensor, config.optics, np.random.default_rng([seed, 1]))
    touches = TouchSet.from_contacts(contacts, rgb, gel, frame)
    return ObjectRecord(
        object_id=spec.object_id,
        category=spec.category,
        prompt=spec.prompt,
        source=spec.source,
        seed=-1 if spec.seed is None else int(spec.seed),
        up=spec.up,
        scale=float(config.scale),
        vertices=np.asarray(mesh.vertices, dtype=np.float64),
        faces=np.asarray(mesh.faces, dtype=np.int32),
        touches=touches,
        warnings=tuple(warnings),
    )


def sensor_contact(contact: ContactConfig, sensor: SensorSpec) -> ContactConfig:
    """``contact`` with the sensor's own gel: a domed sensor presses with its dome."""
    if sensor.gel == "dome":
        return replace(contact, dome=True, dome_height=sensor.dome_height)
    return contact


def render_touches(
    height: np.ndarray,
    press_depth: np.ndarray,
    sensor: SensorSpec,
    config: GenerateConfig,
    calibration: CalibrationTable,
    seed: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Gel deformation and optics for a stack of height maps, the camera noise of touch k
    drawn k-th from one stream seeded by ``seed``.

    Args:
        height: (K, H, W) float32 object indentation, metres.
        press_depth: (K,) press depth of each touch, metres.

    Returns:
        gel (K, H, W) float32 metres and rgb (K, H, W, 3) uint8.
    """
    rng = np.random.default_rng(seed)
    pairs = [render_touch(h, d, sensor, config, calibration, rng)
             for h, d in zip(height, press_depth, strict=True)]
    h, w = sensor.rows, sensor.cols
    gel = np.stack([g for g, _ in pairs]) if pairs else np.zeros((0, h, w), np.float32)
    rgb = np.stack([c for _, c in pairs]) if pairs else np.zeros((0, h, w, 3), np.uint8)
    return gel, rgb


def render_touch(
    height: np.ndarray,
    press_depth: float | np.floating,
    sensor: SensorSpec,
    config: GenerateConfig,
    calibration: CalibrationTable,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """One touch's gel (H, W) float32 metres and image (H, W, 3) uint8; draws its camera noise
    from ``rng`` (the stream of its object, in touch order)."""
    deformation = calibrated_deformation(config.deformation, calibration.meta)
    gel = deform_gel(height, float(press_depth), deformation).astype(np.float32)
    contact = (height > deformation.contact_scale * press_depth
               if calibration.shadows is not None else None)  # measured shadows
    return gel, render_tactile(gel, calibration, sensor, config.optics, rng, contact)


def dataset_attrs(config: GenerateConfig, calibration: CalibrationTable) -> dict:
    """Root attributes of a generated dataset; ``generator`` is compared on resume."""
    return {
        "sensor": get_sensor(config.sensor).to_dict(),
        "generator": config.to_dict(),
        "calibration": {"source": config.calibration, "sensor": calibration.sensor,
                        "bins": calibration.bins, **calibration.meta},
    }


def _simulate_task(args: tuple[ObjectSpec, GenerateConfig, CalibrationTable]
                   ) -> ObjectRecord | dict:
    """One object's record, or ``{"object_id", "error"}`` when it cannot be simulated (a
    broken mesh file, no valid touch): that object is reported and left out."""
    spec, config, calibration = args
    try:
        return simulate_object(spec, config, calibration)
    except TactbenchError as err:
        return {"object_id": spec.object_id, "error": str(err)}


def generate(
    specs: Sequence[ObjectSpec],
    config: GenerateConfig,
    out: Path,
    jobs: int = 1,
    show_progress: bool = True,
    executor: str = "local",
    address: str | None = None,
) -> list[dict]:
    """Generate (or resume) a dataset of simulated touches at ``out``.

    Objects already complete in ``out`` (or in its ``.partial/`` folder from an interrupted run)
    are skipped. Each object is one task of the executor (``tactbench.executor``: ``jobs``
    local processes, or Ray tasks with ``executor="ray"``); the tasks return records and this
    process alone writes them. Returns one summary dict per object simulated in this call (with
    ``error`` for objects that produced no valid touch or whose task was lost; those are left
    out of the file and reported).
    """
    from tqdm import tqdm

    run = ExecutorConfig(executor, jobs, address)
    ids = [s.object_id for s in specs]
    duplicated = sorted({i for i in ids if ids.count(i) > 1})
    if duplicated:
        raise TactbenchError(f"object ids repeat ({', '.join(duplicated[:3])}); give unique files")
    sensor = get_sensor(config.sensor)
    if isinstance(config.sensor, str) and config.sensor not in SENSORS:
        config = replace(config, sensor=sensor)  # a file's description travels to the workers
    calibration = load_calibration(config.calibration, sensor)
    results: list[dict] = []
    with DatasetWriter(out, dataset_attrs(config, calibration), order=ids) as writer:
        todo = [s for s in specs if s.object_id not in writer.done_ids()]
        bar = tqdm(total=len(todo), desc="generate", unit="object", disable=not show_progress)

        def on_result(i: int, value: ObjectRecord | dict | TaskLost) -> None:
            if isinstance(value, TaskLost):
                value = {"object_id": todo[i].object_id,
                         "error": f"object {todo[i].object_id}: {value.reason}; rerun to retry"}
            if isinstance(value, ObjectRecord):
                writer.write(value)
                value = {"object_id": value.object_id, "touches": len(value.touches),
                         "warnings": list(value.warnings)}
            results.append(value)
            bar.update()

        run_tasks(_simulate_task, [(s, config, calibration) for s in todo], run, on_result)
        bar.close()
        if not writer.done_ids():  # every object failed: leave no empty file behind
            writer.release()
            shutil.rmtree(writer.partial_dir, ignore_errors=True)
    return results
