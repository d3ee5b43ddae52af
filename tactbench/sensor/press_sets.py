"""Ball-press sets in the forms users have them, and the seeded held-out split.

A press set is K images of one ball pressed into the gel, the no-contact frame and each press's
contact circle (centre column, centre row, radius; pixels). Three sources:

- image files plus a background frame: circles found with ``find_contact_circle``;
- a CSV ``image,cx,cy,r_px`` (image paths relative to the CSV) plus a background frame;
- Taxim's ``dataPack.npz`` (``f0`` background, ``imgs``, ``touch_center`` (x, y), ``touch_radius``;
  images in OpenCV BGR order, turned to RGB here).

Every image is checked against the sensor's size before any fitting.
"""

from __future__ import annotations

import csv
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tactbench.errors import TactbenchError
from tactbench.images import check_size, read_frame
from tactbench.sensor.circles import find_contact_circle
from tactbench.sensor.presets import SensorSpec

DATAPACK_KEYS = {"f0", "imgs", "touch_center", "touch_radius"}
CSV_COLUMNS = ("image", "cx", "cy", "r_px")


@dataclass(frozen=True, eq=False)
class PressSet:
    """K ball presses of one sensor.

    Attributes:
        images: (K, H, W, 3) uint8 RGB press frames.
        background: (H, W, 3) uint8 RGB no-contact frame.
        circles: (K, 3) float64 contact circles (cx column, cy row, radius), pixels.
        names: K press names (file names, or ``press-NNN``).
        source: where the set came from, for reports.
    """

    images: np.ndarray
    background: np.ndarray
    circles: np.ndarray
    names: tuple[str, ...]
    source: str

    def __len__(self) -> int:
        return len(self.images)

    def subset(self, index: Sequence[int]) -> PressSet:
        """The presses at ``index``, in that order."""
        index = list(index)
        return PressSet(self.images[index], self.background, self.circles[index],
                        tuple(self.names[i] for i in index), self.source)


def _circles_checked(circles: np.ndarray, names: Sequence[str], ball_radius_px: float,
                     sensor: SensorSpec) -> np.ndarray:
    for name, (cx, cy, a) in zip(names, circles, strict=True):
        if not (np.isfinite([cx, cy, a]).all() and a > 0):
            raise TactbenchError(f"press {name}: circle ({cx}, {cy}, {a}) is not a positive "
                                 "finite radius; fix the press list")
        if a >= 1.1 * ball_radius_px:  # 10 %: the circle fit's own error
            raise TactbenchError(
                f"press {name}: contact circle of {a:.1f} px is wider than a ball of "
                f"{ball_radius_px * sensor.pixel_size * 1e3:g} mm radius "
                f"({ball_radius_px:.1f} px at {sensor.pixel_size * 1e3:g} mm/px); check "
                "--ball-radius and the sensor's pixel_size")
    return circles


def _find_circles(images: np.ndarray, background: np.ndarray, names: Sequence[str]
                  ) -> np.ndarray:
    circles = []
    for name, img in zip(names, images, strict=True):
        try:
            circles.append(find_contact_circle(img, background))
        except TactbenchError as err:
            raise TactbenchError(f"{name}: {err}") from None
    return np.asarray(circles, dtype=np.float64)


def _read_frames(image_paths: Sequence[str | Path], background_path: str | Path,
                 sensor: SensorSpec) -> tuple[np.ndarray, np.ndarray]:
    """(K, H, W, 3) press images and the (H, W, 3) background, each checked against the
    sensor's size (the background first)."""
    background = read_frame(background_path, sensor.name, sensor.rows, sensor.cols,
                            "background")
    images = [read_frame(p, sensor.name, sensor.rows, sensor.cols) for p in image_paths]
    return np.stack(images), background


def read_image_presses(image_paths: Sequence[str | Path], background_path: str | Path,
                       sensor: SensorSpec, ball_radius_m: float) -> PressSet:
    """Press image files and the no-contact frame; circles found automatically."""
    if not image_paths:
        raise TactbenchError("no press images given; give at least 10 ball presses")
    images, background = _read_frames(image_paths, background_path, sensor)
    names = tuple(Path(p).name for p in image_paths)
    circles = _find_circles(images, background, names)
    return PressSet(images, background, _circles_checked(
        circles, names, ball_radius_m / sensor.pixel_size, sensor), names,
        f"{len(names)} images")


def read_csv_presses(path: str | Path, background_path: str | Path | None, sensor: SensorSpec,
                     ball_radius_m: float) -> PressSet:
    """A CSV of ``image,cx,cy,r_px`` rows (pixels; image paths relative to the CSV)."""
    path = Path(path)
    if background_path is None:
        raise TactbenchError(f"--presses {path} needs --background NO_CONTACT_IMAGE")
    try:
        with open(path, newline="") as fh:
            rows = list(csv.DictReader(fh))
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        raise TactbenchError(f"cannot read press list {path} ({type(err).__name__}); give a "
                             "CSV with columns image,cx,cy,r_px") from None
    if not rows or not set(CSV_COLUMNS) <= set(rows[0]):
        raise TactbenchError(f"press list {path} needs a header {','.join(CSV_COLUMNS)} and "
                             "one row per press")
    try:
        circles = np.array([[float(r["cx"]), float(r["cy"]), float(r["r_px"])] for r in rows])
    except (TypeError, ValueError):
        raise TactbenchError(f"press list {path}: cx, cy and r_px must be numbers (pixels)"
                             ) from None
    images, background = _read_frames([path.parent / r["image"] for r in rows],
                                      background_path, sensor)
    names = tuple(Path(r["image"]).name for r in rows)
    return PressSet(images, background, _circles_checked(
        circles, names, ball_radius_m / sensor.pixel_size, sensor), names, f"{path.name}")


def read_datapack(path: str | Path, sensor: SensorSpec, ball_radius_m: float) -> PressSet:
    """Taxim's ``dataPack.npz`` (BGR images; ``touch_center`` is (x = column, y = row))."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            missing = DATAPACK_KEYS - set(data.files)
            if missing:
                raise TactbenchError(f"{path} lacks {', '.join(sorted(missing))}; give Taxim's "
                                     "dataPack.npz or a CSV press list")
            arrays = {k: np.asarray(data[k]) for k in (*DATAPACK_KEYS, "names")
                      if k in data.files}
    except FileNotFoundError:
        raise TactbenchError(f"press set {path} does not exist") from None
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as err:
        raise TactbenchError(f"{path} is not a readable npz ({type(err).__name__}); give "
                             "Taxim's dataPack.npz") from None
    imgs, f0 = arrays["imgs"], arrays["f0"]
    if imgs.dtype != np.uint8 or imgs.ndim != 4 or f0.dtype != np.uint8:
        raise TactbenchError(f"{path}: imgs must be (K, H, W, 3) uint8 and f0 (H, W, 3) uint8")
    for what, shape in ((f"background f0 of {path}", f0.shape), (f"images of {path}",
                                                                  imgs.shape[1:])):
        check_size(what, shape, sensor.name, sensor.rows, sensor.cols)
    centre = np.asarray(arrays["touch_center"], dtype=np.float64).reshape(-1, 2)
    radius = np.asarray(arrays["touch_radius"], dtype=np.float64).reshape(-1)
    if not len(centre) == len(radius) == len(imgs):
        raise TactbenchError(f"{path}: {len(imgs)} images but {len(centre)} centres and "
                             f"{len(radius)} radii")
    names = [str(n) for n in arrays.get("names", [])]
    names = tuple(names[:len(imgs)]) if len(names) >= len(imgs) else tuple(
        f"press-{k:03d}" for k in range(len(imgs)))
    circles = np.column_stack([centre, radius])
    rgb = np.ascontiguousarray(imgs[..., ::-1])
    return PressSet(rgb, np.ascontiguousarray(f0[..., ::-1]), _circles_checked(
        circles, names, ball_radius_m / sensor.pixel_size, sensor), names, path.name)


def read_press_set(sensor: SensorSpec, ball_radius_m: float, *,
                   presses: str | Path | None = None, images: Sequence[str | Path] = (),
                   background: str | Path | None = None) -> PressSet:
    """The press set of ``tactbench calibrate``: ``presses`` (a .csv or a dataPack .npz) or
    ``images`` with their ``background``."""
    if presses is not None:
        if images:
            raise TactbenchError("give either --presses FILE or press IMAGES, not both")
        suffix = Path(presses).suffix.lower()
        if suffix == ".npz":
            return read_datapack(presses, sensor, ball_radius_m)
        if suffix == ".csv":
            return read_csv_presses(presses, background, sensor, ball_radius_m)
        raise TactbenchError(f"--presses {presses}: give a .csv (image,cx,cy,r_px) or Taxim's "
                             "dataPack.npz")
    if not images or background is None:
        raise TactbenchError("give ball-press IMAGES and --background NO_CONTACT_IMAGE, "
                             "--presses FILE, or --synthetic N")
    return read_image_presses(images, background, sensor, ball_radius_m)


def split_presses(n: int, holdout: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(train, held-out) press indices, sorted: a seeded permutation's first
    ``round(holdout * n)`` presses are held out (at least one when ``holdout`` > 0)."""
    if not 0.0 <= holdout < 1.0:
        raise TactbenchError(f"--holdout {holdout} must be in [0, 1); 0.2 holds out a fifth")
    held = 0 if holdout == 0 else max(1, int(round(holdout * n)))
    if n - held < 3:
        raise TactbenchError(f"{n} presses leave {n - held} to fit after holding out {held}; "
                             "give more presses or a smaller --holdout")
    order = np.random.default_rng(seed).permutation(n)
    return np.sort(order[held:]), np.sort(order[:held])
