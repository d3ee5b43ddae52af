"""``ActiveTouchEnv``: the benchmark as a Gymnasium environment, one requested touch a step.

Each step runs ``generate``'s own pipeline (contact -> deformation -> optics, the same configs
and seeds) for one touch. Requesting candidate i (the discrete action) makes exactly the touch
``generate`` makes at candidate i; touches requested in ``generate``'s stored order get its
images bit for bit, since touch k draws its camera noise k-th from the object's stream.

Spaces (H x W: the sensor's image, N: ``config.contact.candidates``; normalised frame: world /
scale, the object's bounding-box centre at 0 and its diagonal 1):

- action, ``action="discrete"``: ``Discrete(N)``, the index of a candidate; its approach line is
  ``info["candidates"][i]``. ``action="continuous"``: ``Box(-1, 1, (6,), float64)``, a start
  point (3, normalised) and a direction of motion (3, made unit); the sensor moves from the
  start along the direction and touches the first surface it meets.
- observation, a ``Dict``: ``image`` (H, W, 3) uint8, ``pose`` (4, 4) float64 world_T_sensor
  in metres, ``valid`` 0/1; with ``perception="oracle"`` also ``depth`` (H, W) float32 metres,
  ``normal`` (H, W, 3) float32 sensor frame and ``mask`` (H, W) int8, as the dataset stores
  them. A rejected request (no contact, blocked, sensor inside) has ``valid`` 0 and zeros.
- reward: always 0; scoring a reconstruction is the harness's job.
- ``reset`` info: ``object_id``, ``category``, ``prompt``, ``scale`` (m per normalised unit),
  ``budget`` K, ``sensor`` (the sensor's description), ``candidates`` (N, 6) approach lines
  (an entry point on the workspace sphere of radius 0.5 + standoff and a unit direction of
  motion, normalised: the line, not where along it the surface is), ``protocol_order`` (N,)
  the fixed farthest-point order ``generate`` tries them in, ``no_contact`` (H, W, 3) uint8
  and ``touches`` (none yet).
- ``step`` info: ``touches`` (every valid touch so far in the dataset's form: the arrays of a
  ``TouchSet``, ``TouchSet(**info["touches"])``, with ``approach_start``: the whole line from
  its entry point when the simulator found the sensor's tube along it clear, else the last
  standoff),
  ``candidate`` (-1 for a continuous request), ``rejected`` (the reason or None), ``requests``.
- the episode terminates after K valid touches and is truncated after ``max_requests``
  requests (default N).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from tactbench.active.objects import ActiveObject, ObjectSource
from tactbench.active.paths import approach_start
from tactbench.active.truth import Sealed
from tactbench.contact.config import ContactConfig
from tactbench.contact.poses import NORMAL, RADIAL, Approach
from tactbench.contact.press import sensor_rays
from tactbench.contact.raycast import Scene
from tactbench.contact.touch import Touch, candidate_set, evaluate_candidate, stack_touches
from tactbench.dataset import TouchSet
from tactbench.dataset.schema import OPTIONAL_TOUCH_FIELDS, TOUCH_FIELD_NAMES
from tactbench.errors import TactbenchError
from tactbench.pipeline import GenerateConfig, render_touch, sensor_contact
from tactbench.seeding import object_seed
from tactbench.sensor.calibration import CalibrationTable, load_calibration
from tactbench.sensor.optics import no_contact_frame
from tactbench.sensor.presets import get_sensor

ENV_ID = "tactbench/ActiveTouch-v0"
PERCEPTIONS = ("oracle", "image")
ACTIONS = ("discrete", "continuous")
TOUCH_KEYS = TOUCH_FIELD_NAMES + tuple(f.name for f in OPTIONAL_TOUCH_FIELDS)


def line_approach(scene: Scene, start: np.ndarray, move: np.ndarray) -> Approach | None:
    """The approach of a sensor moving from ``start`` along the unit ``move`` (world): the
    first surface it meets (None: it meets none); radial when the line runs through the
    object's centre (the origin), as ``generate``'s radial approaches do."""
    hits = scene.cast(start[None], move[None])
    if not (hits.surface[0] and np.isfinite(hits.t[0])):
        return None
    through_centre = np.linalg.norm(np.cross(start, move)) < 1e-9 * max(
        float(np.linalg.norm(start)), 1e-12)
    return Approach(-move, start, start + hits.t[0] * move, RADIAL if through_centre else NORMAL)


def candidate_lines(approaches: list[Approach | None], points: np.ndarray, radius: float,
                    scale: float) -> np.ndarray:
    """(N, 6) float64 normalised approach lines: the point where each candidate's approach
    line enters the sphere of ``radius`` (normalised) and the unit direction of motion (-a).
    An occluded candidate gets its radial line."""
    out = np.zeros((len(points), 6))
    for i, (ap, p) in enumerate(zip(approaches, points, strict=True)):
        if ap is None:
            a = p / max(float(np.linalg.norm(p)), 1e-12)
            start = np.zeros(3)
        else:
            a, start = ap.direction, ap.start / scale
        sa = float(start @ a)
        t = -sa + np.sqrt(max(sa * sa - float(start @ start) + radius * radius, 0.0))
        out[i, :3] = start + t * a
        out[i, 3:] = -a
    return out


class ActiveTouchEnv(gym.Env):
    """Touch one object at a time where a policy asks (see the module docstring).

    Args:
        shapes: the objects, a ``--shapes`` argument (default the ci set), or
        data: a dataset file whose meshes and generate settings are used instead, or
        objects: the objects themselves (``ActiveObject``; what executor tasks carry).
        touches: K, valid touches per episode.
        perception: "oracle" (observations carry the exact maps) or "image".
        action: "discrete" (candidate index) or "continuous" (start point and direction).
        config: generate settings (default: the dataset's, else ``generate``'s defaults with
            ``touches`` candidates' worth of oversampling).
        calibration: a loaded table (default: ``config.calibration`` for the sensor).
        max_requests: requests before truncation (default: the number of candidates).
    """

    metadata = {"render_modes": []}

    def __init__(self, shapes: str | None = "ci", data: str | None = None, touches: int = 20,
                 objects: Sequence[ActiveObject] | None = None,
                 perception: str = "oracle", action: str = "discrete",
                 config: GenerateConfig | None = None,
                 calibration: CalibrationTable | None = None,
                 max_requests: int | None = None) -> None:
        if perception not in PERCEPTIONS:
            raise TactbenchError(f"perception {perception!r}; choose {' or '.join(PERCEPTIONS)}")
        if action not in ACTIONS:
            raise TactbenchError(f"action {action!r}; choose {' or '.join(ACTIONS)}")
        if int(touches) != touches or touches < 1:
            raise TactbenchError(f"touches={touches} must be a whole number >= 1")
        self.source = ObjectSource(None if data or objects else shapes, data, objects)
        if config is None:
            config = (GenerateConfig.from_dict(self.source.attrs["generator"]) if data
                      else GenerateConfig(contact=ContactConfig(touches=int(touches))))
        self.config = config
        self.sensor = get_sensor(config.sensor)
        self.contact = sensor_contact(config.contact, self.sensor)
        self.calibration = calibration or load_calibration(config.calibration, self.sensor)
        self.budget = int(touches)
        self.perception = perception
        self.n_candidates = self.contact.candidates
        self.max_requests = int(max_requests or self.n_candidates)
        self.observation_space = observation_space(self.sensor.rows, self.sensor.cols,
                                                   perception == "oracle")
        self.action_space: spaces.Space = (
            spaces.Discrete(self.n_candidates) if action == "discrete"
            else spaces.Box(-1.0, 1.0, (6,), np.float64))
        self._truth: Sealed | None = None
        self._touches: list[dict[str, np.ndarray]] = []
        self._no_contact: np.ndarray | None = None
        self._requests = 0

    # -- gymnasium API -------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Start an episode on ``options["object"]`` (default: one drawn with ``seed``)."""
        super().reset(seed=seed)
        options = options or {}
        ids = self.source.ids
        object_id = options.get("object") or ids[int(self.np_random.integers(len(ids)))]
        obj = self.source.get(str(object_id))
        scale = float(self.config.scale)
        world = obj.mesh(scale)
        oseed = object_seed(self.config.seed, obj.object_id)
        scene = Scene(world)
        cands = candidate_set(scene, world, np.zeros(3), self.contact, oseed)
        radius = 0.5 + self.contact.standoff / scale
        lines = candidate_lines(cands.approaches, cands.points / scale, radius, scale)
        self._truth = Sealed(scene=scene, rays=sensor_rays(self.sensor, self.contact),
                             candidates=cands, lines=lines,
                             render_rng=np.random.default_rng(oseed))
        self._no_contact = no_contact_frame(self.calibration, self.sensor, self.config.optics,
                                            np.random.default_rng([oseed, 1]))
        self._touches, self._requests = [], 0
        info = {"object_id": obj.object_id, "category": obj.category, "prompt": obj.prompt,
                "scale": scale, "budget": self.budget, "sensor": self.sensor.to_dict(),
                "candidates": lines.copy(),
                "protocol_order": np.array(cands.order, dtype=np.int64),
                "no_contact": self._no_contact.copy(), "touches": self.touch_set()}
        return self._empty_observation(), info

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool,
                                         dict[str, Any]]:
        """Touch where ``action`` asks; see the module docstring for what comes back."""
        if self._truth is None:
            raise TactbenchError("call reset() before step()")
        if len(self._touches) >= self.budget or self._requests >= self.max_requests:
            raise TactbenchError("the episode is over; call reset()")
        self._requests += 1
        with self._truth.unsealed() as truth:
            candidate, result, line = self._request(truth, action)
            if isinstance(result, Touch):
                touch = self._record(truth, result, line)
        if isinstance(result, Touch):
            self._touches.append(touch)
            obs = self._observation(touch)
        else:
            obs = self._empty_observation()
        info = {"touches": self.touch_set(), "candidate": candidate, "requests": self._requests,
                "rejected": None if isinstance(result, Touch) else result}
        terminated = len(self._touches) >= self.budget
        truncated = not terminated and self._requests >= self.max_requests
        return obs, 0.0, terminated, truncated, info

    # -- the simulation ------------------------------------------------------------------
    def _request(self, truth: Sealed, action: Any
                 ) -> tuple[int, Touch | str, tuple[np.ndarray, np.ndarray]]:
        """The candidate index (-1: continuous), the touch or rejection, and the request's
        approach line (world entry point, unit direction of motion)."""
        cands = truth.candidates
        if isinstance(self.action_space, spaces.Discrete):
            i = int(action)
            if not 0 <= i < self.n_candidates:
                raise TactbenchError(f"action {action!r} is not a candidate index 0-"
                                     f"{self.n_candidates - 1}")
            line = truth.lines[i]
            result = evaluate_candidate(truth.scene, truth.rays, cands.approaches[i],
                                        float(cands.depths[i]), self.sensor, self.contact, i)
            return i, result, (line[:3] * self.config.scale, line[3:])
        start, move = self._action_line(np.asarray(action, dtype=np.float64))
        result = evaluate_candidate(truth.scene, truth.rays,
                                    line_approach(truth.scene, start, move),
                                    float(self.contact.press_depth), self.sensor,
                                    self.contact, -1)
        return -1, result, (start, move)

    def _action_line(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A continuous action's world start point and unit direction of motion."""
        if action.shape != (6,) or not np.isfinite(action).all():
            raise TactbenchError(f"a continuous action is 6 finite numbers (start, direction), "
                                 f"got shape {action.shape}")
        length = float(np.linalg.norm(action[3:]))
        if length < 1e-9:
            raise TactbenchError("the action's direction is zero; give a direction of motion")
        return action[:3] * self.config.scale, action[3:] / length

    def _record(self, truth: Sealed, touch: Touch, line: tuple[np.ndarray, np.ndarray]
                ) -> dict[str, np.ndarray]:
        """One touch's dataset fields: pressed maps, the gel and image (next noise), and where
        its free approach began (``approach_start``)."""
        maps = stack_touches(truth.scene, truth.rays, [touch], self.sensor, self.contact)
        gel, rgb = render_touch(maps["height"][0], maps["press_depth"][0], self.sensor,
                                self.config, self.calibration, truth.render_rng)
        out = {k: maps[k][0] for k in TOUCH_KEYS if k in maps}
        radius = 0.5 * min(self.sensor.width, self.sensor.height)
        start = approach_start(truth.scene, line[0], line[1], touch.approach.hit, radius,
                               touch.approach.start)
        out.update(gel=gel, rgb=rgb, approach_start=start)
        return out

    # -- observations --------------------------------------------------------------------
    def touch_set(self) -> dict[str, np.ndarray]:
        """The valid touches so far in the dataset's form: ``TouchSet``'s fields as stacked
        arrays, with the no-contact frame (``TouchSet(**touches)`` makes the record's)."""
        if not self._touches:
            empty = TouchSet.empty(self.sensor.rows, self.sensor.cols)
            out = {k: getattr(empty, k) for k in TOUCH_KEYS if k != "approach_start"}
            out["approach_start"] = np.zeros((0, 3))
        else:
            out = {k: np.stack([t[k] for t in self._touches]) for k in TOUCH_KEYS}
        return {**out, "no_contact": self._no_contact.copy()}

    def _observation(self, touch: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        obs = {"image": touch["rgb"], "pose": touch["pose"], "valid": np.int64(1)}
        if self.perception == "oracle":
            obs.update(depth=touch["depth"], normal=touch["normal"],
                       mask=touch["mask"].astype(np.int8))
        return obs

    def _empty_observation(self) -> dict[str, np.ndarray]:
        obs = {k: np.zeros(s.shape, s.dtype) for k, s in self.observation_space.items()}
        return {**obs, "valid": np.int64(0)}


def observation_space(rows: int, cols: int, oracle: bool) -> spaces.Dict:
    """The observation space of a rows x cols sensor (see the module docstring)."""
    items: dict[str, spaces.Space] = {
        "image": spaces.Box(0, 255, (rows, cols, 3), np.uint8),
        "pose": spaces.Box(-np.inf, np.inf, (4, 4), np.float64),
        "valid": spaces.Discrete(2),
    }
    if oracle:
        items.update(depth=spaces.Box(0.0, np.inf, (rows, cols), np.float32),
                     normal=spaces.Box(-1.0, 1.0, (rows, cols, 3), np.float32),
                     mask=spaces.MultiBinary([rows, cols]))
    return spaces.Dict(items)
