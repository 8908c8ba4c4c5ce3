"""The paper's grid maze (§3.1, Fig. 2), as a Gymnasium env and as N envs in one numpy program.

The transition rule lives in `maze_step`, a pure function over arrays of positions
`[n, 2]`; `GridMaze` (the reference, n = 1), `BatchedGridMaze` (training) and
`GridMaze.tabular_mdp` (value iteration) all call it, so they cannot drift apart.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .. import checks
from .batched import BatchedEnv

__all__ = ["DEFAULT_LAYOUT", "MOVES", "MazeSpec", "make_maze", "maze_step", "observe", "GridMaze",
           "BatchedGridMaze"]

DEFAULT_LAYOUT: tuple[str, ...] = (
    "S.......",
    ".##..#..",
    "..#..#..",
    "....#...",
    "##..#.#.",
    "...#..#.",
    ".#...#..",
    "...#...G",
)
"""8×8 maze after Fig. 2: `S` start, `G` goal, `#` obstacle, `.` free. Every free cell reaches G."""

MOVES = np.array([[-1, 0], [1, 0], [0, -1], [0, 1]], dtype=np.int64)
"""Row/col offsets of the actions 0 up, 1 down, 2 left, 3 right (the paper's order), [4, 2]."""

CELL_PX = 32


@dataclass(frozen=True, eq=False)
class MazeSpec:
    """A validated maze and its reward constants: the static data both env classes share."""

    obstacle: np.ndarray  # [H, W] bool
    start: np.ndarray  # [2] int64
    goal: np.ndarray  # [2] int64
    free_starts: np.ndarray  # [K, 2] int64, free non-goal cells in row-major order
    goal_reward: float
    obstacle_reward: float
    distance_scale: float
    max_steps: int
    random_start: bool

    @property
    def shape(self) -> tuple[int, int]:
        return self.obstacle.shape


def _parse_layout(layout: Sequence[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Layout strings → (obstacle [H, W] bool, start [2], goal [2]); checks every free cell reaches G."""
    if isinstance(layout, str) or not all(isinstance(row, str) for row in layout):
        raise ValueError(f"layout must be a sequence of strings, got {layout!r}")
    if len(layout) < 2 or len({len(row) for row in layout}) != 1 or len(layout[0]) < 2:
        raise ValueError(f"layout must be at least 2×2 with rows of equal length, got {list(layout)!r}")
    grid = np.array([list(row) for row in layout])  # [H, W] of single characters
    if not np.isin(grid, list("SG#.")).all() or (grid == "S").sum() != 1 or (grid == "G").sum() != 1:
        raise ValueError(f"layout may hold only 'S', 'G', '#', '.', with exactly one 'S' and one 'G', "
                         f"got {list(layout)!r}")
    obstacle = grid == "#"
    goal = np.argwhere(grid == "G")[0]
    reached, queue = {tuple(goal)}, deque([tuple(goal)])
    while queue:  # breadth-first search from G over free cells
        cell = np.array(queue.popleft())
        for nxt in map(tuple, cell + MOVES):
            if 0 <= nxt[0] < grid.shape[0] and 0 <= nxt[1] < grid.shape[1] and not obstacle[nxt] \
                    and nxt not in reached:
                reached.add(nxt)
                queue.append(nxt)
    cut_off = [tuple(map(int, c)) for c in np.argwhere(~obstacle) if tuple(c) not in reached]
    if cut_off:
        raise ValueError(f"layout has free cells that cannot reach 'G': {cut_off}")
    return obstacle, np.argwhere(grid == "S")[0], goal


def make_maze(layout: Sequence[str] = DEFAULT_LAYOUT, goal_reward: float = 1.0,
              obstacle_reward: float = -1.0, distance_scale: float = 0.1, max_steps: int = 100,
              random_start: bool = False) -> MazeSpec:
    """Validate the maze kwargs (see `GridMaze`'s Arguments); a bad value raises `ValueError`."""
    obstacle, start, goal = _parse_layout(layout)
    free = ~obstacle
    free[tuple(goal)] = False
    return MazeSpec(obstacle, start, goal, np.argwhere(free), checks.real(goal_reward, "goal_reward"),
                    checks.real(obstacle_reward, "obstacle_reward"),
                    checks.real(distance_scale, "distance_scale", 0, low_open=True),
                    checks.count(max_steps, "max_steps"), checks.flag(random_start, "random_start"))


def maze_step(maze: MazeSpec, pos: np.ndarray,
              action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One deterministic move for n agents: the whole transition rule of §3.1.

    `pos` [n, 2] int64 and `action` [n] in 0..3 → (new_pos [n, 2] int64, reward [n] float64,
    terminated [n] bool, success [n] bool). Off-grid moves keep the position (the outer wall);
    entering an obstacle ends the episode with `obstacle_reward`, entering G with `goal_reward`;
    otherwise reward = −distance_scale · d / d_max with d the Manhattan distance from the new cell
    to G and d_max = (H−1)+(W−1), so it rises toward 0 nearer G. An agent already on an obstacle
    or on G stays put with reward 0 and terminated True (absorbing, as in `tabular_mdp`).
    """
    h, w = maze.shape
    done = maze.obstacle[pos[:, 0], pos[:, 1]] | (pos == maze.goal).all(axis=1)
    moved = pos + MOVES[action]
    inside = ((moved >= 0) & (moved < (h, w))).all(axis=1, keepdims=True)
    new_pos = np.where(inside & ~done[:, None], moved, pos)
    hit = maze.obstacle[new_pos[:, 0], new_pos[:, 1]] & ~done
    success = (new_pos == maze.goal).all(axis=1) & ~done
    dist = np.abs(new_pos - maze.goal).sum(axis=1)
    reward = -maze.distance_scale * dist / (h + w - 2)
    reward = np.where(hit, maze.obstacle_reward, np.where(success, maze.goal_reward, reward))
    return new_pos, np.where(done, 0.0, reward), done | hit | success, success


def observe(maze: MazeSpec, pos: np.ndarray) -> np.ndarray:
    """Positions [n, 2] → observations [n, 2] float32 = (row/(H−1), col/(W−1)) in [0, 1]."""
    return (pos / (np.array(maze.shape) - 1)).astype(np.float32)


def _draw_start(maze: MazeSpec, rng: np.random.Generator) -> np.ndarray:
    """The episode's start cell [2]: S, or (random_start) a uniform free non-goal cell from `rng`."""
    if maze.random_start:
        return maze.free_starts[rng.integers(len(maze.free_starts))].copy()
    return maze.start.copy()


class GridMaze(gym.Env):
    """The maze of the MSR paper (§3.1, Fig. 2): walk from the start to the goal, avoiding obstacles.

    ## Description
    An agent (red square) moves on an H×W grid (default 8×8, `DEFAULT_LAYOUT`) with black
    obstacle cells and a goal (green circle). Walking into the outer wall leaves it in place;
    walking into an obstacle kills it. The dense reward grows as the agent nears the goal, so
    reaching the goal or dying makes the reward jump: the *saltation* MSR magnifies (§3.1).

    ## Action Space
    `Discrete(4)`: 0 up, 1 down, 2 left, 3 right.

    ## Observation Space
    `Box(0, 1, shape=(2,), float32)`: the agent's cell scaled, (row/(H−1), col/(W−1)).

    ## Rewards
    `goal_reward` for entering the goal, `obstacle_reward` for entering an obstacle, otherwise
    −distance_scale · d / d_max, d the Manhattan distance from the new cell to the goal,
    d_max = (H−1)+(W−1): in [−distance_scale, 0), never 0, strictly larger nearer the goal.

    ## Starting State
    The `S` cell, or with `random_start=True` a cell drawn uniformly from the free non-goal
    cells with `self.np_random`.

    ## Episode End
    Terminated on entering the goal (`info["success"]` True) or an obstacle; truncated after
    `max_steps` steps otherwise. `info` holds `"success"` (bool) and `"position"` (row, col).

    ## Arguments
    - `layout`: sequence of equal-length strings over `S G # .`, at least 2×2, one `S`, one `G`,
      every free cell connected to `G`. Default `DEFAULT_LAYOUT`.
    - `goal_reward` (finite, default 1.0), `obstacle_reward` (finite, default −1.0).
    - `distance_scale`: size of the distance shaping, finite and > 0 (default 0.1).
    - `max_steps`: integer ≥ 1 (default 100). `random_start`: bool (default False).
    - `render_mode`: None, `"rgb_array"` (uint8 [H·32, W·32, 3]) or `"ansi"` (text grid).
    """

    metadata = {"render_modes": ["rgb_array", "ansi"], "render_fps": 4}

    def __init__(self, layout: Sequence[str] = DEFAULT_LAYOUT, goal_reward: float = 1.0,
                 obstacle_reward: float = -1.0, distance_scale: float = 0.1, max_steps: int = 100,
                 random_start: bool = False, render_mode: str | None = None):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, "
                             f"got {render_mode!r}")
        self.maze = make_maze(layout, goal_reward, obstacle_reward, distance_scale, max_steps,
                               random_start)
        self.render_mode = render_mode
        self.observation_space = spaces.Box(0.0, 1.0, shape=(2,), dtype=np.float32)
        self.action_space = spaces.Discrete(4)
        self._pos = self.maze.start.copy()
        self._elapsed = 0

    def _info(self, success: bool) -> dict:
        return {"success": success, "position": (int(self._pos[0]), int(self._pos[1]))}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._pos = _draw_start(self.maze, self.np_random)
        self._elapsed = 0
        return observe(self.maze, self._pos[None])[0], self._info(False)

    def step(self, action):
        if not self.action_space.contains(action):
            raise ValueError(f"action must be an integer in 0..3, got {action!r}")
        pos, reward, terminated, success = maze_step(self.maze, self._pos[None],
                                                     np.array([action], dtype=np.int64))
        self._pos = pos[0]
        self._elapsed += 1
        truncated = self._elapsed >= self.maze.max_steps and not terminated[0]
        return (observe(self.maze, pos)[0], float(reward[0]), bool(terminated[0]), bool(truncated),
                self._info(bool(success[0])))

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("GridMaze.render() called with render_mode=None; pass render_mode.")
            return None
        if self.render_mode == "ansi":
            rows = [["#" if o else "." for o in row] for row in self.maze.obstacle]
            rows[self.maze.goal[0]][self.maze.goal[1]] = "G"
            rows[self._pos[0]][self._pos[1]] = "A"
            return "\n".join("".join(row) for row in rows) + "\n"
        return self._rgb()

    def _rgb(self) -> np.ndarray:
        """Fig. 2 look: white cells, grey grid lines, black obstacles, green goal, red agent."""
        c, (h, w) = CELL_PX, self.maze.shape
        img = np.full((h * c, w * c, 3), 255, dtype=np.uint8)
        img[np.kron(self.maze.obstacle, np.ones((c, c), dtype=bool))] = 0
        img[::c], img[:, ::c], img[-1], img[:, -1] = 200, 200, 200, 200
        yy, xx = np.mgrid[0:c, 0:c] - (c - 1) / 2
        gr, gc = self.maze.goal * c
        img[gr:gr + c, gc:gc + c][yy**2 + xx**2 <= (0.4 * c) ** 2] = (0, 170, 0)
        ar, ac, m = self._pos[0] * c, self._pos[1] * c, c // 6
        img[ar + m:ar + c - m, ac + m:ac + c - m] = (220, 0, 0)
        return img

    def tabular_mdp(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The exact MDP over all H·W cells (state = row·W + col), built from `maze_step`.

        Returns next_state [H·W, 4] int64, reward [H·W, 4] float64, terminal [H·W, 4] bool
        (the transition ends the episode). Obstacle and goal cells are absorbing: next_state
        is the cell itself, reward 0, terminal True. Truncation (`max_steps`) is not modelled.
        """
        h, w = self.maze.shape
        cells = np.argwhere(np.ones((h, w), dtype=bool))  # [H·W, 2], row-major
        pos = np.repeat(cells, 4, axis=0)
        new_pos, reward, terminated, _ = maze_step(self.maze, pos, np.tile(np.arange(4), h * w))
        next_state = (new_pos[:, 0] * w + new_pos[:, 1]).reshape(h * w, 4)
        return next_state, reward.reshape(h * w, 4), terminated.reshape(h * w, 4)


class BatchedGridMaze(BatchedEnv):
    """`num_envs` independent `GridMaze`s as one numpy program: a `gymnasium.vector.VectorEnv`
    (for training), made by `gym.make_vec("msr_tutorial/GridMaze-v0", num_envs=n)` with the
    maze kwargs of `GridMaze` (its Arguments, `render_mode` aside).

    Env i agrees step for step with a `GridMaze` reset with seed s_i (see `BatchedEnv`); no
    autoreset; its state (`get_state`) is plain arrays, so a trainer can checkpoint it.
    """

    _STATE = ("_elapsed", "_pos")

    def __init__(self, num_envs: int, **maze_kwargs):
        super().__init__(num_envs, spaces.Box(0.0, 1.0, shape=(2,), dtype=np.float32), n_actions=4)
        self.maze = make_maze(**maze_kwargs)
        self._pos = np.tile(self.maze.start, (self.num_envs, 1))  # [n, 2] int64

    @property
    def positions(self) -> np.ndarray:
        """The agents' cells (row, col), [n, 2] int64 (a copy): what a rollout scene draws."""
        return self._pos.copy()

    def _start(self, i: int, rng: np.random.Generator) -> None:
        self._pos[i] = _draw_start(self.maze, rng)

    def _obs(self) -> np.ndarray:
        return observe(self.maze, self._pos)

    def step(self, actions: np.ndarray):
        """Advance all envs by `actions` [n] int in 0..3.

        Returns obs [n, 2] float32, reward [n] float64, terminated [n] bool, truncated [n] bool,
        info {"success": [n] bool, "_success": [n] bool (all True)}.
        """
        actions = self._check_actions(actions)
        self._pos, reward, terminated, success = maze_step(self.maze, self._pos, actions)
        self._elapsed += 1
        truncated = (self._elapsed >= self.maze.max_steps) & ~terminated
        return observe(self.maze, self._pos), reward, terminated, truncated, self._info(success)
