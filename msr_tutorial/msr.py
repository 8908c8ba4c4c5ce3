"""MSR, "magnify saltatory reward": the paper's method as pure numpy functions (§3.2, Algorithm 1).

When the reward of a step jumps sharply against the previous step's reward (a *saltation*),
MSR magnifies it (positive jump) or shrinks it (negative jump) before the transition is
stored in the replay buffer. The environment's own reward is never changed.

    r'_t = r_t + σ,  r'_{t-1} = r_{t-1} + σ                         (eq. 9, 10)
    ρ    = (r'_t − r'_{t-1}) / min(|r'_t|, |r'_{t-1}|)               (eq. 8)
    λ    = sgn(r_t − r_{t-1}),  x = ρ + λ                            (eq. 12)
    f(x) = arctan(x · π/2 / η)                                       (eq. 11)
    r*_t = r'_t + (f(x) − λ) · |r'_t|   if x > η or x < −η           (eq. 13, Algorithm 1)
    r*_t = r_t                          otherwise

Since ρ and λ share the sign of r_t − r_{t−1}, a positive saltation (x > η) has λ = 1 and
f(x) ∈ (arctan(π/2), π/2): the reward grows by less than (π/2 − 1)·|r'_t|. A negative one
mirrors it. Note f(η) = arctan(π/2) ≈ 1.0039, not exactly 1 as §3.2 says.
"""

from __future__ import annotations

import numpy as np

__all__ = ["magnify", "saltation_x", "msr_reward", "msr_episode", "MSRTransform", "ablate", "MAX_GAIN"]

MAX_GAIN = np.pi / 2 - 1
"""Bound on the relative change: |r* − r'| < (π/2 − 1)·|r'| (from arctan's range)."""


def _check_positive(value, name: str) -> np.ndarray:
    """`value` (a number or an array of them, no bools) as float64, every element finite and > 0."""
    arr = _numbers(value, name, f"finite and > 0 (allowed range: 0 < {name} < inf)")
    if not (np.all(np.isfinite(arr)) and np.all(arr > 0)):
        raise ValueError(f"{name} must be finite and > 0 (allowed range: 0 < {name} < inf), got {value!r}")
    return arr


def _numbers(value, name: str, what: str = "a number or an array of numbers") -> np.ndarray:
    """`value` as float64: numbers only. A string ("10") or a bool is refused, not converted:
    `np.asarray("10", dtype=float)` would quietly parse it."""
    kind = np.asarray(value).dtype.kind
    if kind not in "iuf":
        raise ValueError(f"{name} must be {what}, got {value!r}")
    return np.asarray(value, dtype=np.float64)


def magnify(x, eta):
    """The paper's bounded magnification f(x) = arctan(x · π/2 / η) (eq. 11).

    `f(±η) = ±arctan(π/2) ≈ ±1.0039`; `f → ±π/2` as `x → ±∞`. Works elementwise on floats
    and arrays; η must be finite and > 0.
    """
    eta = _check_positive(eta, "eta")
    out = np.arctan(_numbers(x, "x") * (np.pi / 2) / eta)
    return out.item() if out.ndim == 0 else out


def _x(r_t: np.ndarray, prev: np.ndarray, sigma: float):
    """x = ρ + λ of eq. 8–12 on validated float64 arrays; returns (x, λ, r'_t)."""
    rp_t, rp_prev = r_t + sigma, prev + sigma
    lam = np.sign(r_t - prev)
    num = rp_t - rp_prev
    den = np.minimum(np.abs(rp_t), np.abs(rp_prev))
    with np.errstate(divide="ignore", invalid="ignore"):
        rho = np.where(den > 0, num / np.where(den > 0, den, 1.0), np.sign(num) * np.inf)
    return rho + lam, lam, rp_t  # x = ±inf where a shifted reward is exactly 0


def saltation_x(r_t, r_prev, sigma: float = 1e-8):
    """The saltation measure x = ρ + λ of eq. 8–12: ρ = (r'_t − r'_prev) / min(|r'_t|, |r'_prev|)
    with r' = r + σ, λ = sgn(r_t − r_prev). MSR rewrites a step where |x| > η. ±inf where a
    shifted reward is exactly 0; NaN where `r_prev` is NaN (an episode's first step). Floats or
    arrays (a float for scalar inputs)."""
    sigma = float(_check_positive(sigma, "sigma"))
    r_t_arr, r_prev_arr = _numbers(r_t, "r_t"), _numbers(r_prev, "r_prev")
    x = _x(r_t_arr, r_prev_arr, sigma)[0]
    return x.item() if x.ndim == 0 else x


def _msr(r_t: np.ndarray, r_prev: np.ndarray, eta: np.ndarray, sigma: float):
    """Core of Algorithm 1 on validated float64 arrays; returns (r*, modified mask)."""
    first = np.isnan(r_prev)
    prev = np.where(first, r_t, r_prev)  # first step: no previous reward, so no saltation
    x, lam, rp_t = _x(r_t, prev, sigma)  # arctan(±inf) = ±π/2 stays finite
    modified = ((x > eta) | (x < -eta)) & ~first
    f = np.arctan(np.where(modified, x, 0.0) * (np.pi / 2) / eta)
    r_star = np.where(modified, rp_t + (f - lam) * np.abs(rp_t), r_t)
    return r_star, modified


def msr_reward(r_t, r_prev, eta, sigma: float = 1e-8, *, return_mask: bool = False):
    """The reward MSR stores for a transition (eq. 8–13, Algorithm 1).

    Args:
        r_t: the environment's raw reward of this step (float or array).
        r_prev: the raw reward of the previous step of the same episode, broadcastable with
            `r_t`; NaN means "first step of the episode" and leaves `r_t` unchanged.
        eta: the slope/threshold η > 0 (scalar or per-element array; paper: 2 for the maze
            and UAV, 5 for LunarLander).
        sigma: the shift σ > 0 that keeps ρ defined when a reward is 0 (eq. 9, 10).
        return_mask: also return the boolean mask of modified elements.

    Returns:
        r* with the shape of the broadcast inputs (a float for scalar inputs), and the mask
        if `return_mask`. Finite for every finite input, also where r + σ = 0.

    Raises:
        ValueError: η or σ not finite and > 0; `r_t` not finite; `r_prev` ±inf.
    """
    eta_arr = _check_positive(eta, "eta")
    sigma_arr = _check_positive(sigma, "sigma")
    r_t_arr = _numbers(r_t, "r_t")
    r_prev_arr = _numbers(r_prev, "r_prev")
    if not np.all(np.isfinite(r_t_arr)):
        raise ValueError(f"r_t must be finite (NaN and ±inf are not rewards), got {r_t!r}")
    if np.any(np.isinf(r_prev_arr)):
        raise ValueError(f"r_prev must be finite, or NaN for the first step of an episode, got {r_prev!r}")
    r_star, modified = _msr(r_t_arr, r_prev_arr, eta_arr, float(sigma_arr))
    if r_star.ndim == 0:
        r_star, modified = r_star.item(), bool(modified)
    return (r_star, modified) if return_mask else r_star


def msr_episode(rewards, eta, sigma: float = 1e-8, *, return_mask: bool = False):
    """The rewards MSR stores for one episode's raw rewards, in order: each step against the one
    before it, the first against nothing (so it passes). `msr_reward(r, r_prev, eta)` with r_prev
    = [NaN, r_0, …, r_{T−2}]; the same keywords and returns."""
    r = _numbers(rewards, "rewards").reshape(-1)
    return msr_reward(r, np.r_[np.nan, r[:-1]], eta, sigma, return_mask=return_mask)


class MSRTransform:
    """Per-agent MSR state for N agents in lockstep: tracks r_{t−1}, applies Algorithm 1.

    Each agent has its own on/off switch and η. `r_prev` is NaN at every episode start, so
    the first step of an episode passes unchanged (it has no previous reward).

    Args:
        enabled: bool [n_agents], MSR on for that agent.
        eta: float [n_agents] (or scalar), η of each agent (ignored where disabled).
        sigma: σ of eq. 9–10.
    """

    def __init__(self, enabled, eta, sigma: float = 1e-8):
        self.enabled = np.asarray(enabled, dtype=bool).reshape(-1)
        n = self.enabled.shape[0]
        eta = np.broadcast_to(np.asarray(eta, dtype=np.float64), (n,)).copy()
        eta[~self.enabled] = 1.0  # placeholder for agents without MSR
        self.eta = _check_positive(eta, "eta")
        self.sigma = float(_check_positive(sigma, "sigma"))
        self.r_prev = np.full(n, np.nan)

    def __call__(self, raw_reward: np.ndarray, done: np.ndarray):
        """Transform one step's raw rewards [n_agents]; `done` [n_agents] marks episode ends.

        Returns (stored reward [n_agents] float64, modified [n_agents] bool).
        """
        raw = np.asarray(raw_reward, dtype=np.float64)
        if not np.all(np.isfinite(raw)):
            raise ValueError(f"raw_reward must be finite; the environment returned {raw[~np.isfinite(raw)]}")
        r_star, modified = _msr(raw, self.r_prev, self.eta, self.sigma)
        modified &= self.enabled
        stored = np.where(modified, r_star, raw)
        self.r_prev = np.where(done, np.nan, raw)
        return stored, modified


def ablate(raw_reward: np.ndarray, stored: np.ndarray, modified: np.ndarray, terminated: np.ndarray,
           msr_on: str = "all", terminal_scale: float = 1.0, reward_scale: float = 1.0):
    """The ablations' changes to what `MSRTransform` stores (all off by default: returns its input).

    `msr_on`: "all" (MSR as the paper has it), "steps" (non-terminating transitions only: a
    terminating one stores its raw reward) or "terminal" (terminating ones only);
    `terminal_scale`: the stored reward of a terminating transition multiplied by it;
    `reward_scale`: every stored reward multiplied by it. Returns (stored, modified), as the
    transform does; the raw reward is not changed.
    """
    if msr_on != "all":
        raw = terminated if msr_on == "steps" else ~terminated
        stored, modified = np.where(raw, raw_reward, stored), modified & ~raw
    if terminal_scale != 1.0:
        stored = np.where(terminated, stored * terminal_scale, stored)
    if reward_scale != 1.0:
        stored = stored * reward_scale
    return stored, modified
