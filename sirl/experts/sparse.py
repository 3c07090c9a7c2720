"""The sparse expert: the dense expert queried every few metres, as a Monte Carlo Gaussian control prior.

:class:`SparseExpert` queries the dense expert only every ``interval_m`` metres of driving and holds its
command in between (``mode="hold"``) or gives no prior in between (``mode="gap"``). Each query is a Monte
Carlo estimate: the dense expert is run on ``n_samples`` noisy copies of its measurements (noise scale from
the weather); their mean action is the prior's mean mu_psi (the brake decided by the samples' majority,
:func:`monte_carlo_action`), the sample std is reported. :class:`ControlPrior` is the interface any prior
offers to :class:`sirl.wrappers.PriorInfoWrapper`.
"""

from __future__ import annotations

from numbers import Real
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

from sirl.config import PriorConfig as _P  # the prior's defaults
from sirl.envs.dynamics import BRAKE_THRESHOLD, GREEN
from sirl.experts.dense import STANDING_SPEED, STOP_GAP, DenseExpert, gap_to_stop_line
from sirl.experts.perception import ExpertParams, Perception

# What limits the dense expert's speed where it knows best (sirl.experts.dense: DenseExpert.reasons): anything
# but the road itself (its cruise speed, or a curve). Waiting pedestrians ("caution") and an obstacle lower the
# speed it aims at; the others count as a hazard where they hold its acceleration at least HAZARD_SLOWDOWN below
# the free road's (a leader far ahead, whose IDM term is small, does not).
HAZARDS = ("caution", "obstacle", "light", "vehicle", "pedestrian", "crossing")
HAZARD_SLOWDOWN = 0.5  # m/s^2
PEDESTRIAN_HAZARDS = ("caution", "pedestrian")  # slowed near a waiting pedestrian, or braking for one
FLAGS = ("hazard", "swerve", "pedestrian")  # the flags a query raises (SparseExpert.query)


class ControlPrior(Protocol):
    """Any prior usable with :class:`~sirl.wrappers.PriorInfoWrapper`: ``reset(seed)`` and ``__call__() -> dict``."""

    def reset(self, seed: int | None = None) -> None: ...

    def __call__(self) -> dict[str, Any]: ...


class SparseExpert:
    """The dense expert queried every ``interval_m`` metres of driving (the paper's control prior).

    ``mode="hold"`` holds the last query's command in between; ``mode="gap"`` gives no prior in between
    (its ``std`` is infinite there, so a product of Gaussians falls back on the other factor; as a
    driver it still holds the last command). A query also happens every ``standstill_requery_s``
    seconds while the ego stands still, or a held brake would never be released.

    Each query runs the dense expert on ``n_samples`` noisy copies of its measurements (see
    :meth:`Perception.noisy`; every std times ``noise_scale``), or once noise-free when ``n_samples == 1``;
    ``mean`` is the prior's mu_psi, ``sample_std`` the spread across samples. ``sigma`` (the paper's
    sigma_psi, a hyper-parameter in the agent's normalised action units) is what ``__call__`` reports as
    ``std`` in ``hold`` mode and at query points.

    ``flagged_interval_m`` (beyond the paper; ``None``, the paper's, is off): the query interval [m] while the
    last query raised one of the flags ``flagged_keys`` (of :data:`FLAGS`; default the swerve and pedestrian
    flags), so that the prior is queried more often where it steers round an obstacle or slows for a pedestrian,
    and every ``interval_m`` elsewhere. The stop-line margin (:class:`DenseExpert`'s ``hold_m``) stays
    ``interval_m``. The queries it adds are counted as any other (:attr:`query_odometer`). The interval is set at
    each distance-triggered query; a standstill re-query that raises a flag leaves the next one where it was due.

    ``requery_on_light_change`` (beyond the paper; ``False``, the paper's, is off): a query also where the light of
    the next stop line ahead (within the dense expert's ``horizon``) has changed its state since the last query,
    so that a held "go" is re-decided when that light turns amber, and a held stop when it turns green. These
    queries are counted in :attr:`light_queries` and leave the distance schedule as it was.

    ``stop_line_hold`` (beyond the paper; ``False``, the paper's, is off): a query that finds the car standing with
    its centre before the next stop line, at the place where the dense expert stops for it, while that light is
    not green, brakes, whatever its samples say (:func:`stands_at_stop_line`, read at the ego's own position and
    speed, as :meth:`next_light` reads the light). The dense expert's light rule holds a standing car before the
    line, but each Monte Carlo sample reads its own noisy position (0.1 m std): a car that stopped for another
    hazard with its centre a few centimetres before the line has about half its samples past it, and where those
    are the majority the prior drives over the line on red. A query the hold turns into a brake raises the hazard
    flag (it is a light's stop) and is counted in :attr:`stop_line_holds`.
    """

    MODES = ("hold", "gap")
    swerve = False  # also for an expert restored from a checkpoint written before the flag existed
    pedestrian = False  # the same
    flagged_interval_m = _P.flagged_interval_m  # the same, for the option
    flagged_keys = _P.flagged_keys
    requery_on_light_change = False  # the same
    light_queries = 0
    stop_line_hold = False  # the same
    stop_line_holds = 0
    _light_at_query = None

    def __init__(self, env: gym.Env, interval_m: float = _P.interval_m, mode: str = _P.mode,
                 n_samples: int = _P.n_samples, sigma: float = 0.01, noise_scale: float = 1.0,
                 standstill_requery_s: float = 1.0, params: ExpertParams | None = None, seed: int | None = None,
                 flagged_interval_m: float | None = _P.flagged_interval_m,
                 flagged_keys: tuple[str, ...] | list[str] = _P.flagged_keys,
                 requery_on_light_change: bool = _P.requery_on_light_change,
                 stop_line_hold: bool = _P.stop_line_hold) -> None:  # fmt: skip
        if not _metres(interval_m):
            raise ValueError(f"interval_m: bad value {interval_m!r}; allowed: a number of metres > 0")
        if flagged_interval_m is not None and not (_metres(flagged_interval_m) and flagged_interval_m <= interval_m):
            raise ValueError(f"flagged_interval_m: bad value {flagged_interval_m!r}; allowed: None or a number of "
                             f"metres > 0 and at most interval_m ({interval_m})")  # fmt: skip
        keys = [flagged_keys] if isinstance(flagged_keys, str) else list(flagged_keys)
        if not keys or any(k not in FLAGS for k in keys) or len(set(keys)) < len(keys):
            raise ValueError(f"flagged_keys: bad value {flagged_keys!r}; allowed: distinct names of {list(FLAGS)}")
        if not isinstance(requery_on_light_change, bool):
            raise ValueError(f"requery_on_light_change: bad value {requery_on_light_change!r}; allowed: true or false")
        if not isinstance(stop_line_hold, bool):
            raise ValueError(f"stop_line_hold: bad value {stop_line_hold!r}; allowed: true or false")
        if mode not in self.MODES:
            raise ValueError(f"mode: bad value {mode!r}; allowed: {list(self.MODES)}")
        if not (isinstance(n_samples, int) and not isinstance(n_samples, bool) and n_samples >= 1):
            raise ValueError(f"n_samples: bad value {n_samples!r}; allowed: an integer >= 1")
        if not (isinstance(sigma, int | float) and np.isfinite(sigma) and sigma > 0):
            raise ValueError(f"sigma: bad value {sigma!r}; allowed: a number > 0")
        if not (isinstance(noise_scale, int | float) and np.isfinite(noise_scale) and noise_scale >= 0):
            raise ValueError(f"noise_scale: bad value {noise_scale!r}; allowed: a number >= 0")
        self.env = env
        self.interval_m, self.mode, self.n_samples = float(interval_m), mode, n_samples
        self.flagged_interval_m = None if flagged_interval_m is None else float(flagged_interval_m)
        self.flagged_keys = tuple(keys)
        self.requery_on_light_change = requery_on_light_change
        self.stop_line_hold = stop_line_hold
        self.dense = DenseExpert(env, params, hold_m=self.interval_m)
        self.sigma, self.noise_scale, self.standstill_requery_s = float(sigma), float(noise_scale), standstill_requery_s
        self.rng = _expert_rng(seed)
        self._clear()

    def _clear(self) -> None:
        self.mean = np.zeros(2, dtype=np.float32)
        self.sample_std = np.zeros(2, dtype=np.float32)
        self.fresh = False
        self.hazard = False
        self.swerve = False
        self.pedestrian = False
        self._odometer = 0.0
        self._last_xy: np.ndarray | None = None
        self._next_query = 0.0
        self._last_query_time = -np.inf
        self.query_odometer: list[float] = []  # odometer [m] at each distance-triggered query
        self.standstill_queries = 0
        self.light_queries = 0  # queries on a change of the next light's state (requery_on_light_change)
        self.stop_line_holds = 0  # queries the stop-line hold turned into a brake (stop_line_hold)
        self._light_at_query: tuple[int, int] | None = None  # (stop line, its light's state) at the last query

    def reset(self, seed: int | None = None) -> None:
        """Forget the held command; call after ``env.reset`` (the wrapper does)."""
        if seed is not None:
            self.rng = _expert_rng(seed)
        self._clear()

    def query(self) -> tuple[np.ndarray, np.ndarray]:
        """Monte Carlo estimate of the dense expert's action: ``(mean, sample std)``. Sets :attr:`hazard`:
        whether any sample's speed was limited by one of :data:`HAZARDS` (not by the road alone); and
        :attr:`swerve`: whether any sample steers around an obstacle (its centre line shifted sideways at the
        pursuit target: passing it, or holding the shift while it waits), which slows it down only where it
        squeezes past; and :attr:`pedestrian`: whether that hazard was a pedestrian (a sample slowed to the
        caution speed near a waiting one, or braking for one: :data:`PEDESTRIAN_HAZARDS`), a subset of the
        hazard flag."""
        z = Perception.from_env(self.env)
        if self.n_samples == 1 or self.noise_scale == 0.0:
            a = self.dense.plan(z)
            out = a.astype(np.float32), np.zeros(2, dtype=np.float32)
        else:
            std = self.env.unwrapped.weather.position_noise
            out = monte_carlo_action(self.dense.plan_batch(z.noisy(self.rng, std, self.noise_scale, k=self.n_samples)))
        self.hazard = is_hazard(self.dense.reasons, self.dense.slowdown)
        self.swerve = bool(np.any(self.dense.swerve))
        self.pedestrian = is_hazard(self.dense.reasons, self.dense.slowdown, PEDESTRIAN_HAZARDS)
        if self.stop_line_hold and out[0][1] >= BRAKE_THRESHOLD and self._at_stop_line():
            mean = out[0].copy()
            mean[1] = 0.0
            out = mean, out[1]
            self.hazard = True
            self.stop_line_holds += 1
        return out

    def _at_stop_line(self) -> bool:
        """Whether the car stands where the dense expert stops for the next stop line, before it, on amber or red
        (:func:`stands_at_stop_line` at the ego's own position and speed)."""
        light = self.next_light()
        if light is None:
            return False
        u = self.env.unwrapped
        s_stop = u.route.stop_lines[light[0]][0]
        gap = (
            gap_to_stop_line(s_stop, u.route_s, u.ego_params.length, self.dense.params.stop_margin) - self.dense.hold_m
        )
        return stands_at_stop_line(gap, s_stop - u.route_s, float(u.ego[3]), light[1])

    def update(self) -> bool:
        """Advance the odometer to the env's current state and query if due; returns ``fresh``."""
        u = self.env.unwrapped
        xy = u.ego[:2].copy()
        if self._last_xy is not None:
            self._odometer += float(np.hypot(*(xy - self._last_xy)))
        self._last_xy = xy
        due = self._odometer >= self._next_query
        standstill = not due and u.ego[3] < 0.3 and u.time - self._last_query_time >= self.standstill_requery_s - 1e-9
        light = self.next_light() if self.requery_on_light_change else None
        changed = light_changed(self._light_at_query, light) and not (due or standstill)
        if due or standstill or changed:
            self.mean, self.sample_std = self.query()
            self._last_query_time = u.time
            self._light_at_query = light
            if due:
                self.query_odometer.append(self._odometer)
                # from where the query was due, so that the mean interval is interval_m, not more
                self._next_query = max(self._next_query + self._interval(), self._odometer)
            elif standstill:
                self.standstill_queries += 1
            else:
                self.light_queries += 1
        self.fresh = bool(due or standstill or changed)
        return self.fresh

    def next_light(self) -> tuple[int, int] | None:
        """The next stop line of the route ahead of the ego within the dense expert's ``horizon``, as ``(its index
        in the route's stop lines, its light's state)``; ``None`` without one."""
        u = self.env.unwrapped
        for i, (s_stop, j, arm) in enumerate(u.route.stop_lines):
            if s_stop >= u.route_s - 0.5:  # as DenseExpert._light_gaps: a line just crossed is behind
                seen = s_stop - u.route_s <= self.dense.params.horizon
                return (i, int(u.lights[u.town.junction_id[j], arm])) if seen else None
        return None

    def _interval(self) -> float:
        """The distance [m] to the next query: ``flagged_interval_m`` while the last query raised one of
        ``flagged_keys``, ``interval_m`` otherwise."""
        flagged = self.flagged_interval_m is not None and any(getattr(self, k) for k in self.flagged_keys)
        return self.flagged_interval_m if flagged else self.interval_m

    def __call__(self) -> dict[str, Any]:
        """The prior at the env's current state: ``{"mean", "std", "fresh", "sample_std", "hazard", "swerve",
        "pedestrian"}`` (the flags: the last query's, see :meth:`query`; held between queries as the command is)."""
        fresh = self.update()
        std = np.full(2, self.sigma, dtype=np.float32)
        if self.mode == "gap" and not fresh:
            std = np.full(2, np.inf, dtype=np.float32)
        return {"mean": self.mean.copy(), "std": std, "fresh": fresh, "sample_std": self.sample_std.copy(),
                "hazard": self.hazard, "swerve": self.swerve, "pedestrian": self.pedestrian}  # fmt: skip

    def act(self) -> np.ndarray:
        """Drive: the held (or fresh) command."""
        self.update()
        return self.mean.copy()

    def mean_query_interval(self) -> float:
        """Mean distance [m] between consecutive distance-triggered queries of this episode."""
        q = np.asarray(self.query_odometer)
        return float(np.diff(q).mean()) if len(q) > 1 else float("nan")


def light_changed(at_query: tuple[int, int] | None, now: tuple[int, int] | None) -> bool:
    """Whether the light of the same stop line has changed its state since the last query (each ``(stop line,
    state)`` or ``None``, :meth:`SparseExpert.next_light`); a line coming into view or left behind is no change."""
    return at_query is not None and now is not None and at_query[0] == now[0] and at_query[1] != now[1]


def stands_at_stop_line(gap_m: float, to_line_m: float, speed: float, state: int) -> bool:
    """Whether a car brakes for a stop line by the dense expert's light rule for a standing car: it stands (speed
    [m/s] below :data:`STANDING_SPEED`) with its centre ``to_line_m`` [m] before the line (> 0: it has not crossed
    it), the light ``state`` is amber or red, and ``gap_m``, the gap [m] to where the expert stops (its front the
    stop margin and the hold margin before the line), is below :data:`STOP_GAP`, where the expert brakes at once.
    Farther back it creeps up to that place, as the expert does."""
    return speed < STANDING_SPEED and to_line_m > 0.0 and state != GREEN and gap_m < STOP_GAP


def is_hazard(reasons: np.ndarray, slowdown: np.ndarray, kinds: tuple[str, ...] = HAZARDS) -> bool:
    """Whether any sample of a plan was slowed by a hazard: its reason one of ``kinds`` (of :data:`HAZARDS`), and
    for those that act on the acceleration (not on the speed aimed at) a slowdown of at least
    :data:`HAZARD_SLOWDOWN`."""
    unknown = sorted(set(kinds) - set(HAZARDS))
    if unknown:
        raise ValueError(f"kinds: bad value {unknown[0]!r}; allowed: any of {list(HAZARDS)}")
    reasons, slowdown = np.asarray(reasons, dtype=object), np.asarray(slowdown, dtype=float)
    aimed = np.isin(reasons, ("caution", "obstacle")) & np.isin(reasons, kinds)
    braking = np.isin(reasons, kinds) & ~aimed & (slowdown >= HAZARD_SLOWDOWN)
    return bool((aimed | braking).any())


def monte_carlo_action(acts: np.ndarray, brake_threshold: float = BRAKE_THRESHOLD) -> tuple[np.ndarray, np.ndarray]:
    """The Monte Carlo samples ``acts`` (``(k, 2)``: steer, throttle) as one action: ``(mean, sample std)``.

    The mean of the samples, except that the brake is decided by their majority. The env brakes when the
    throttle is below ``brake_threshold`` (0.005), and the dense expert's samples either brake (throttle 0)
    or drive (at least 0.005): the plain mean of a few braking samples among driving ones (or of a few
    barely-driving ones among braking ones) can fall on the other side of the threshold than most samples,
    e.g. 5 of 8 braking and 3 at 0.3 give 0.1125, no brake. Where the mean's side contradicts a strict
    majority (more than half of the samples), the throttle is the mean of the majority's samples (0 for a
    braking majority). Ties and agreeing means keep the plain mean, so the hedge of a mixed query (e.g. 3 of
    8 braking among samples at 0.3 give 0.1875, a slow-down) stays. Steering and the std are of all samples.
    """
    acts = np.asarray(acts)
    # the mean and std in the samples' own dtype (float32 from the dense expert): bit-identical to the plain
    # mean where the majority agrees; the brake test in float64, as the env makes it (float(throttle) < 0.005)
    mean = acts.mean(0).astype(np.float64)
    std = acts.std(0, ddof=1) if len(acts) > 1 else np.zeros(acts.shape[1])
    brakes = acts[:, 1].astype(np.float64) < brake_threshold
    n_brake, k = int(brakes.sum()), len(acts)
    if 2 * n_brake != k:  # a strict majority
        majority_brakes = 2 * n_brake > k
        if (mean[1] < brake_threshold) != majority_brakes:  # the mean says otherwise: the majority's mean
            mean[1] = acts[brakes == majority_brakes, 1].astype(np.float64).mean()
    return mean.astype(np.float32), std.astype(np.float32)


def _metres(x) -> bool:
    """Whether ``x`` is a finite number > 0 (not a bool)."""
    return isinstance(x, Real) and not isinstance(x, bool) and bool(np.isfinite(x)) and x > 0


def _expert_rng(seed: int | None) -> np.random.Generator:
    """The expert's own stream: seeded from the episode's seed but not the same bits as the env's ``np_random``."""
    return np.random.default_rng(None if seed is None else [seed, 0x5EED])
