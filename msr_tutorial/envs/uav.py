"""The paper's UAV obstacle-avoidance search (§4.1, Fig. 10–11, eq. 14), as a Gymnasium env and
as N envs in one numpy program.

The transition rule lives in `uav_step`, a pure function over arrays of poses (positions `[n, 2]`,
headings `[n]`); episodes are drawn by `draw_episode`. `UAVSearch` (the reference, n = 1) and
`BatchedUAVSearch` (training) both call them, so they cannot drift apart.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .. import checks
from .batched import BatchedEnv

__all__ = ["DEFAULT_OBSTACLES", "UAVSpec", "radar", "target_detected", "uav_step", "observe", "draw_episode",
           "UAVSearch", "BatchedUAVSearch"]

DEFAULT_OBSTACLES: tuple[tuple[float, float, float], ...] = (
    (2.0, 7.5, 0.9), (5.0, 8.0, 0.7), (8.0, 7.0, 1.1), (3.5, 4.5, 1.2),
    (6.8, 4.2, 0.8), (1.8, 1.8, 0.6), (5.2, 1.6, 0.9), (8.5, 1.5, 0.5),
)
"""Fixed layout after Fig. 11: eight circles (x, y, r) in the 10×10 arena, every gap between two
circles (or a circle and the wall) at least 0.9 wide."""

TURN_SIGN = np.array([0.0, -1.0, 1.0])
"""Heading change per action in units of `turn`: 0 keep, 1 clockwise, 2 counterclockwise."""

RENDER_PX = 400
_DRAW_CHUNK, _MAX_DRAWS = 64, 10_240


def _wrap(angle: np.ndarray) -> np.ndarray:
    """Angles to [−π, π)."""
    return (angle + np.pi) % (2 * np.pi) - np.pi


@dataclass(frozen=True, eq=False)
class UAVSpec:
    """The task's validated constants (see `UAVSearch`'s Arguments); a bad value raises `ValueError`.

    Angles are given in degrees; `turn_rad` and `beam_offsets` [n_beams] (radians, clockwise-most
    first) are derived. `obstacles` becomes a float64 array [k, 3] of (x, y, r).
    """

    size: float = 10.0
    obstacles: Sequence = DEFAULT_OBSTACLES
    clearance: float = 0.5
    min_distance: float = 4.0
    speed: float = 0.25
    turn: float = 15.0
    n_beams: int = 9
    radar_arc: float = 180.0
    radar_range: float = 3.0
    capture_radius: float = 0.5
    reward_target: float = 10.0
    reward_collision: float = -10.0
    mu1: float = 1.0
    mu2: float = -0.05 / math.pi
    mu3: float = -0.05
    max_steps: int = 200

    def __post_init__(self):
        def put(name, value):
            object.__setattr__(self, name, value)

        put("size", checks.real(self.size, "size", 0, low_open=True))
        try:
            obstacles = np.array(self.obstacles, dtype=np.float64)
            obstacles = np.zeros((0, 3)) if obstacles.size == 0 else obstacles
            ok = obstacles.ndim == 2 and obstacles.shape[1] == 3 and np.isfinite(obstacles).all() \
                and (obstacles[:, 2] > 0).all()
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise ValueError(f"obstacles must be a [k, 3] array of finite (x, y, r) with r > 0, "
                             f"got {self.obstacles!r}")
        put("obstacles", obstacles)
        put("clearance", checks.real(self.clearance, "clearance", 0, self.size / 2, high_open=True))
        put("min_distance", checks.real(self.min_distance, "min_distance", 0))
        put("speed", checks.real(self.speed, "speed", 0, low_open=True))
        put("turn", checks.real(self.turn, "turn", 0, 180, low_open=True))
        put("n_beams", checks.count(self.n_beams, "n_beams"))
        put("radar_arc", checks.real(self.radar_arc, "radar_arc", 0, 360))
        put("radar_range", checks.real(self.radar_range, "radar_range", 0, low_open=True))
        put("capture_radius", checks.real(self.capture_radius, "capture_radius", 0, low_open=True))
        for name in ("reward_target", "reward_collision", "mu1", "mu2", "mu3"):
            put(name, checks.real(getattr(self, name), name))
        put("max_steps", checks.count(self.max_steps, "max_steps"))
        arc = math.radians(self.radar_arc)
        put("turn_rad", math.radians(self.turn))
        put("beam_offsets", np.linspace(-arc / 2, arc / 2, self.n_beams) if self.n_beams > 1 else np.zeros(1))
        try:
            draw_episode(self, np.random.default_rng(0))
        except RuntimeError as e:
            raise ValueError(f"obstacles, clearance and min_distance leave no room: {e}") from None

    @property
    def obs_dim(self) -> int:
        return self.n_beams + 4

    def observation_space(self) -> spaces.Box:
        low = np.r_[np.zeros(self.n_beams), -np.ones(4)].astype(np.float32)
        return spaces.Box(low, np.ones(self.obs_dim, dtype=np.float32), dtype=np.float32)


def _to_wall(x: np.ndarray, u: np.ndarray, size: float) -> np.ndarray:
    """Distance along direction component `u` [n, b] from coordinate `x` [n, 1] to the wall ahead."""
    gap = np.where(u > 0, size - x, x)
    return np.divide(gap, np.abs(u), out=np.full_like(u, np.inf), where=u != 0)


def radar(uav: UAVSpec, pos: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """Radar readings [n, n_beams] in [0, 1] for poses `pos` [n, 2], `heading` [n] (radians).

    Beam j points at heading + beam_offsets[j] and reads the distance to the first obstacle
    circle or arena wall along it, over `radar_range` (1 = nothing in range, 0 = inside one).
    """
    ang = heading[:, None] + uav.beam_offsets  # [n, b]
    cos, sin = np.cos(ang), np.sin(ang)
    mx = (pos[:, 0, None] - uav.obstacles[:, 0])[:, None, :]  # [n, 1, k], centre → UAV
    my = (pos[:, 1, None] - uav.obstacles[:, 1])[:, None, :]
    b = cos[..., None] * mx + sin[..., None] * my  # [n, b, k]
    c = mx * mx + my * my - uav.obstacles[:, 2] ** 2  # [n, 1, k], > 0 outside the circle
    disc = b * b - c  # |pos + t·u − centre| = r  ⇔  t² + 2bt + c = 0
    t = -b - np.sqrt(np.maximum(disc, 0.0))  # the nearer root
    t = np.where((disc >= 0) & (t >= 0), t, np.inf).min(-1, initial=np.inf)  # [n, b]
    t = np.where((c <= 0).any(-1), 0.0, t)
    wall = np.minimum(_to_wall(pos[:, 0, None], cos, uav.size), _to_wall(pos[:, 1, None], sin, uav.size))
    wall = np.where(((pos >= 0) & (pos <= uav.size)).all(-1, keepdims=True), wall, 0.0)
    return np.minimum(np.minimum(t, wall), uav.radar_range) / uav.radar_range


def target_detected(uav: UAVSpec, pos: np.ndarray, heading: np.ndarray, target: np.ndarray) -> np.ndarray:
    """[n] bool: the radar sees the target, i.e. it is within `radar_range` and inside the radar's
    arc (±radar_arc/2 about the heading). Obstacles do not hide it (the radar reads the target's
    echo apart from the obstacles')."""
    dx, dy = (target - pos).T
    bearing = np.abs(_wrap(np.arctan2(dy, dx) - heading))
    return (np.hypot(dx, dy) <= uav.radar_range) & (bearing <= math.radians(uav.radar_arc) / 2 + 1e-12)


def _collided(uav: UAVSpec, pos: np.ndarray) -> np.ndarray:
    """[n] bool: `pos` [n, 2] is outside the arena or strictly inside an obstacle circle."""
    dx, dy = pos[:, 0, None] - uav.obstacles[:, 0], pos[:, 1, None] - uav.obstacles[:, 1]  # [n, k]
    return (dx * dx + dy * dy < uav.obstacles[:, 2] ** 2).any(-1) | ((pos < 0) | (pos > uav.size)).any(-1)


def uav_step(uav: UAVSpec, pos: np.ndarray, heading: np.ndarray, target: np.ndarray, action: np.ndarray):
    """One deterministic move for n UAVs: the whole transition rule and eq. 14.

    `pos` [n, 2], `heading` [n] (radians), `target` [n, 2], `action` [n] in 0..2 → (new_pos [n, 2],
    new_heading [n], beams [n, n_beams] (radar at the new pose), reward [n] float64, terminated [n],
    success [n]). Turn by ±`turn`, then fly `speed` along the new heading. Ending strictly inside a
    circle or outside the arena: `reward_collision`; else within `capture_radius` of the target:
    `reward_target`; else mu1·d + mu2·ψ + mu3·d_d with d = old − new target distance, ψ = |angle
    between the velocity and the direction to the target| in [0, π], and d_d = (1 − min(beams)) −
    p_target, where p_target = 1 − (target distance)/radar_range if the radar detects the target
    (`target_detected`, at the new pose) and 0 otherwise. With mu3 < 0 a near obstacle or wall
    costs and a near detected target pays. A UAV already crashed or on the target stays put with
    reward 0 and terminated True (absorbing).
    """
    to_target = target - pos
    dist0 = np.hypot(to_target[:, 0], to_target[:, 1])
    done = _collided(uav, pos) | (dist0 <= uav.capture_radius)
    new_heading = np.where(done, heading, _wrap(heading + TURN_SIGN[action] * uav.turn_rad))
    velocity = uav.speed * np.stack([np.cos(new_heading), np.sin(new_heading)], -1)
    new_pos = np.where(done[:, None], pos, pos + velocity)
    dist1 = np.hypot(target[:, 0] - new_pos[:, 0], target[:, 1] - new_pos[:, 1])
    beams = radar(uav, new_pos, new_heading)
    psi = np.abs(_wrap(new_heading - np.arctan2(to_target[:, 1], to_target[:, 0])))
    near_target = np.where(target_detected(uav, new_pos, new_heading, target), 1.0 - dist1 / uav.radar_range, 0.0)
    d_d = (1.0 - beams.min(-1)) - near_target  # obstacle (or wall) proximity − detected-target proximity
    shaping = uav.mu1 * (dist0 - dist1) + uav.mu2 * psi + uav.mu3 * d_d
    hit = _collided(uav, new_pos) & ~done
    success = (dist1 <= uav.capture_radius) & ~hit & ~done
    reward = np.where(hit, uav.reward_collision, np.where(success, uav.reward_target, shaping))
    return new_pos, new_heading, beams, np.where(done, 0.0, reward), done | hit | success, success


def observe(uav: UAVSpec, pos: np.ndarray, heading: np.ndarray, target: np.ndarray,
            beams: np.ndarray) -> np.ndarray:
    """Observations [n, n_beams + 4] float32: beams, the target in the body frame (forward, left)
    over `size` clipped to [−1, 1], and (cos, sin) of the heading."""
    dx, dy = (target - pos).T
    cos, sin = np.cos(heading), np.sin(heading)
    rel = np.clip(np.stack([cos * dx + sin * dy, cos * dy - sin * dx], -1) / uav.size, -1.0, 1.0)
    return np.concatenate([beams, rel, cos[:, None], sin[:, None]], -1).astype(np.float32)


def draw_episode(uav: UAVSpec, rng: np.random.Generator) -> tuple[np.ndarray, float, np.ndarray]:
    """A start position [2], heading (radians) and target [2] drawn from `rng` (rejection sampling).

    Start and target are uniform over the points at least `clearance` from every circle and wall,
    jointly conditioned on being ≥ `min_distance` apart; the heading is uniform on [−π, π).
    Raises RuntimeError if no valid pair turns up in `_MAX_DRAWS` draws.
    """
    lo, hi = uav.clearance, uav.size - uav.clearance
    for _ in range(_MAX_DRAWS // _DRAW_CHUNK):
        pts = rng.uniform(lo, hi, size=(_DRAW_CHUNK, 2, 2))  # [chunk, (start, target), xy]
        gap = np.sqrt(((pts[:, :, None, :] - uav.obstacles[:, :2]) ** 2).sum(-1)) - uav.obstacles[:, 2]
        ok = (gap >= uav.clearance).all((1, 2)) & (np.hypot(*(pts[:, 0] - pts[:, 1]).T) >= uav.min_distance)
        if ok.any():
            i = int(ok.argmax())
            return pts[i, 0].copy(), float(rng.uniform(-np.pi, np.pi)), pts[i, 1].copy()
    raise RuntimeError(f"no start/target pair in free space at least min_distance apart in {_MAX_DRAWS} draws")


class UAVSearch(gym.Env):
    """The UAV obstacle-avoidance search of the MSR paper (§4.1, Fig. 10–11, eq. 14).

    ## Description
    A UAV flies at constant `speed` in the arena [0, size]² (default 10×10) among fixed circular
    obstacles (`DEFAULT_OBSTACLES`) and must reach a target while avoiding obstacles and walls.
    A radar of `n_beams` rays over a forward arc senses obstacles and walls up to `radar_range`;
    the target's relative position is known (the paper's ground radar and satellite). The dense
    step reward is small; reaching the target or crashing makes it jump: the *saltation* MSR
    magnifies.

    ## Action Space
    `Discrete(3)`: 0 keep the heading, 1 turn clockwise by `turn`, 2 turn counterclockwise by
    `turn`; the UAV turns first, then moves `speed` along its new heading.

    ## Observation Space
    `Box(float32, shape=(n_beams + 4,))` (13 by default), in this order:
    - `[0:n_beams]` radar readings in [0, 1] (distance / radar_range, 1 = nothing in range),
      beam j at heading + (j/(n_beams−1) − 1/2)·radar_arc, i.e. the clockwise-most (right) beam first;
    - `[n_beams:n_beams+2]` the target relative to the UAV in its body frame, (forward, left) / size,
      clipped to [−1, 1];
    - `[n_beams+2:n_beams+4]` (cos, sin) of the heading (angle from +x, counterclockwise).

    The heading is kept although the paper names only the radar and the relative target position:
    the observation holds no absolute position, and the obstacle layout is fixed in the world
    frame, so the world heading (with the beams) is what tells the agent which way the known
    obstacles and walls lie; it is part of the UAV's own state (its compass), not of the target's.

    ## Rewards
    Eq. 14: `reward_target` (r_a = +10) on ending a step within `capture_radius` of the target;
    `reward_collision` (r_b = −10) on ending a step strictly inside an obstacle or outside the arena
    (collision is checked first); otherwise mu1·d + mu2·ψ + mu3·d_d with
    d = decrease of the target distance this step (in [−speed, speed]), ψ = |angle between the
    velocity and the direction to the target| in [0, π], and d_d the paper's "distance between the
    target (or obstacle) and the UAV when the target (or obstacle) is detected", as proximities in
    [0, 1]: d_d = (1 − smallest radar reading) − p_target, where p_target = 1 − (target distance) /
    radar_range while the radar detects the target (within range and arc) and 0 otherwise. One
    coefficient, opposite signs: with mu3 = −0.05 an obstacle or wall close ahead costs up to 0.05
    a step and a detected target close by pays up to 0.05·(1 − capture_radius/radar_range) ≈ 0.042.
    Defaults mu1 = 1, mu2 = −0.05/π, mu3 = −0.05, so |step reward| ≤ mu1·speed + 0.05 + 0.05 = 0.35,
    almost never exactly 0, and the terminal ±10 is a saltation of ~30× against it.
    Why arriving is what pays: the d-terms telescope to (initial − final distance) ≤ size·√2 and
    the ψ-term is ≤ 0; the target term alone could reward staying near the target, but it pays at
    most 0.042 a step: under the trainer's γ = 0.9 loitering there forever is worth at most
    Σ γᵗ·0.042 ≈ 0.42 from it, arriving T steps later 10·γᵀ (> 0.42 for any T < 30; from
    detection, ≤ 3 away, a straight flight takes ≤ 10 steps).

    ## Starting State
    Drawn with `self.np_random` (`draw_episode`): start and target uniform over the points at least
    `clearance` from every obstacle and wall, at least `min_distance` apart, heading uniform.
    `reset(options={"position": (x, y), "heading": rad, "target": (x, y)})` overrides any of
    them after the draw (for hand-made scenes; the generator advances as usual).

    ## Episode End
    Terminated on reaching the target (`info["success"]` True) or colliding; truncated after
    `max_steps` steps otherwise. `info` holds `"success"` (bool) and `"detected"` (the radar sees
    the target: within `radar_range` and the radar's arc, `target_detected`).

    ## Arguments
    The fields of `UAVSpec`, each validated (a bad value raises `ValueError` naming it):
    - `size` > 0 (10); `obstacles` [k, 3] of (x, y, r), r > 0 (`DEFAULT_OBSTACLES`);
      `clearance` in [0, size/2) (0.5); `min_distance` ≥ 0 (4); start and target must fit.
    - `speed` > 0 (0.25 per step); `turn` in (0, 180] degrees (15).
    - `n_beams` integer ≥ 1 (9); `radar_arc` in [0, 360] degrees (180); `radar_range` > 0 (3).
    - `capture_radius` > 0 (0.5); `reward_target` (10), `reward_collision` (−10), `mu1` (1),
      `mu2` (−0.05/π), `mu3` (−0.05): finite numbers.
    - `max_steps` integer ≥ 1 (200). `render_mode`: None or `"rgb_array"` (uint8 [400, 400, 3]).

    ## Calibration
    These defaults and the trainer's `PRESETS["uav"]` were set on plain DQN only (the target term of
    eq. 14 came later, after a first UAV study had run MSR on the env without it: notebook 04a; on
    this env the preset's E_c is 1244–1326). The paper's
    batch 32, γ 0.9, lr 1e-4, replay 50000 and ε 1 → 0.05 were kept. We chose an MLP 64×64, ε
    decaying over 30000 steps, a target copy every 500 steps and 1000 steps of collection. In
    one run of 10 seeds × 1500 episodes this gave E_c = 1203–1326 for every seed, well inside
    5000 episodes and not trivially early (`python -m msr_tutorial train --env uav --seeds 0-9
    --episodes 1500 ...`). No setting was chosen on MSR's results.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, render_mode: str | None = None, **uav_kwargs):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, "
                             f"got {render_mode!r}")
        self.uav = UAVSpec(**uav_kwargs)
        self.render_mode = render_mode
        self.observation_space = self.uav.observation_space()
        self.action_space = spaces.Discrete(3)
        self._pos, self._heading = np.full(2, self.uav.size / 2), 0.0
        self._target, self._beams = self._pos.copy(), np.ones(self.uav.n_beams)
        self._trail: list[np.ndarray] = []
        self._elapsed = 0

    position = property(lambda self: self._pos.copy(), doc="The UAV's position [2] (a copy).")
    heading = property(lambda self: self._heading, doc="The UAV's heading in radians from +x.")
    target = property(lambda self: self._target.copy(), doc="The target's position [2] (a copy).")

    def _obs(self) -> np.ndarray:
        return observe(self.uav, self._pos[None], np.array([self._heading]), self._target[None],
                       self._beams[None])[0]

    def _info(self, success: bool) -> dict:
        detected = bool(target_detected(self.uav, self._pos[None], np.array([self._heading]), self._target[None])[0])
        return {"success": success, "detected": detected}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._pos, self._heading, self._target = draw_episode(self.uav, self.np_random)
        options = dict(options or {})
        if not set(options) <= {"position", "heading", "target"}:
            raise ValueError(f"options may hold only 'position', 'heading', 'target', got {sorted(options)}")
        for key in ("position", "target"):
            if key in options:
                value = np.asarray(options[key], dtype=np.float64)
                if value.shape != (2,) or not np.isfinite(value).all():
                    raise ValueError(f"options[{key!r}] must be a finite (x, y), got {options[key]!r}")
                setattr(self, "_pos" if key == "position" else "_target", value.copy())
        if "heading" in options:
            self._heading = float(_wrap(np.float64(checks.real(options["heading"], "options['heading']"))))
        self._beams = radar(self.uav, self._pos[None], np.array([self._heading]))[0]
        self._trail, self._elapsed = [self._pos.copy()], 0
        return self._obs(), self._info(False)

    def step(self, action):
        if not self.action_space.contains(action):
            raise ValueError(f"action must be an integer in 0..2, got {action!r}")
        pos, heading, beams, reward, terminated, success = uav_step(
            self.uav, self._pos[None], np.array([self._heading]), self._target[None],
            np.array([action], dtype=np.int64))
        self._pos, self._heading, self._beams = pos[0], float(heading[0]), beams[0]
        self._trail.append(self._pos.copy())
        self._elapsed += 1
        truncated = self._elapsed >= self.uav.max_steps and not terminated[0]
        return self._obs(), float(reward[0]), bool(terminated[0]), bool(truncated), self._info(bool(success[0]))

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("UAVSearch.render() called with render_mode=None; pass render_mode.")
            return None
        return self._rgb()

    def _rgb(self) -> np.ndarray:
        """Fig. 11 look: white arena, grey obstacles, orange beams, blue trail, green target, red UAV."""
        uav, px = self.uav, RENDER_PX
        scale = px / uav.size
        img = np.full((px, px, 3), 255, dtype=np.uint8)
        rows, cols = np.mgrid[0:px, 0:px] + 0.5
        wx, wy = cols / scale, uav.size - rows / scale  # pixel centres in world coordinates, y up

        def disk(centre, radius, color):
            img[(wx - centre[0]) ** 2 + (wy - centre[1]) ** 2 <= radius**2] = color

        def line(a, b, color):
            t = np.linspace(0.0, 1.0, int(np.hypot(*(b - a)) * scale) + 2)[:, None]
            p = a + t * (b - a)
            r = np.clip(((uav.size - p[:, 1]) * scale).astype(int), 0, px - 1)
            img[r, np.clip((p[:, 0] * scale).astype(int), 0, px - 1)] = color

        for x, y, r in uav.obstacles:
            disk((x, y), r, (110, 110, 110))
        for offset, reading in zip(uav.beam_offsets, self._beams):
            a = self._heading + offset
            line(self._pos, self._pos + reading * uav.radar_range * np.array([np.cos(a), np.sin(a)]), (255, 170, 60))
        for a, b in zip(self._trail, self._trail[1:]):
            line(a, b, (40, 90, 220))
        disk(self._target, uav.capture_radius, (0, 170, 0))
        line(self._pos, self._pos + 0.45 * np.array([np.cos(self._heading), np.sin(self._heading)]), (120, 0, 0))
        disk(self._pos, 0.18, (220, 0, 0))
        img[[0, -1]], img[:, [0, -1]] = 0, 0
        return img


class BatchedUAVSearch(BatchedEnv):
    """`num_envs` independent `UAVSearch`s as one numpy program: a `gymnasium.vector.VectorEnv`
    (for training), made by `gym.make_vec("msr_tutorial/UAVSearch-v0", num_envs=n)` with the
    `UAVSpec` kwargs of `UAVSearch` (its Arguments, `render_mode` aside).

    Env i agrees step for step with a `UAVSearch` reset with seed s_i (see `BatchedEnv`); no
    autoreset; its state (`get_state`) is plain arrays, so a trainer can checkpoint it.
    """

    _STATE = ("_elapsed", "_pos", "_heading", "_target", "_beams")

    def __init__(self, num_envs: int, **uav_kwargs):
        uav = UAVSpec(**uav_kwargs)
        super().__init__(num_envs, uav.observation_space(), n_actions=3)
        self.uav = uav
        self._pos = np.full((self.num_envs, 2), self.uav.size / 2)  # [n, 2]
        self._heading = np.zeros(self.num_envs)  # [n] radians
        self._target = self._pos.copy()  # [n, 2]
        self._beams = np.ones((self.num_envs, self.uav.n_beams))  # [n, n_beams]

    positions = property(lambda self: self._pos.copy(), doc="UAV positions [n, 2] (a copy).")
    headings = property(lambda self: self._heading.copy(), doc="UAV headings [n], radians from +x.")
    targets = property(lambda self: self._target.copy(), doc="Target positions [n, 2] (a copy).")

    def _obs(self) -> np.ndarray:
        return observe(self.uav, self._pos, self._heading, self._target, self._beams)

    def _start(self, i: int, rng: np.random.Generator) -> None:
        self._pos[i], self._heading[i], self._target[i] = draw_episode(self.uav, rng)

    def _after_reset(self, mask: np.ndarray) -> None:
        self._beams[mask] = radar(self.uav, self._pos[mask], self._heading[mask])

    def step(self, actions: np.ndarray):
        """Advance all envs by `actions` [n] int in 0..2.

        Returns obs [n, obs_dim] float32, reward [n] float64, terminated [n] bool, truncated [n] bool,
        info {"success": [n] bool, "_success": [n] bool (all True)}.
        """
        actions = self._check_actions(actions)
        self._pos, self._heading, self._beams, reward, terminated, success = uav_step(
            self.uav, self._pos, self._heading, self._target, actions)
        self._elapsed += 1
        truncated = (self._elapsed >= self.uav.max_steps) & ~terminated
        return self._obs(), reward, terminated, truncated, self._info(success)
