"""The ground the robot walks on: a height profile along the walking plane's x (issue 30).

A ``Terrain`` is data (a spec string or a list of points, both TOML-able) that builds one
piecewise-linear profile, read by the plant, the NMPC, the summary, the plots and the
viewer alike:

- ``flat``: height 0 everywhere (the paper's ground);
- ``slope:DEG@X``: flat up to x = X [m], then a slope of DEG degrees (+ uphill) for ever;
- ``step:H@X``: a step of H [m] (+ up) at x = X;
- ``stairs:RISE,RUN,N@X``: N steps of RISE [m] (+ up) every RUN [m], the first at x = X;
- ``points:X,H;X,H;...`` (or the TOML list ``points = [[X, H], ...]``): the profile through
  those points, x non-decreasing; two points at the same x are a vertical edge. The
  height is flat before the first point and after the last.

Heights are right-continuous at an edge (the ground at an edge's x is the level after
it). An edge is a vertical jump of the profile; a sole is "across an edge" when an edge
lies strictly between its heel (the ankle) and its toe.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from .errors import ConfigError, is_finite_number

#: Spec kinds ``Terrain.spec`` accepts (module docstring).
KINDS = ("flat", "slope", "step", "stairs", "points")
#: Largest |slope| accepted [deg], |height| of any point [m], and number of stairs.
MAX_SLOPE_DEG, MAX_HEIGHT, MAX_STAIRS = 30.0, 5.0, 200
_FORMS = ("flat, slope:DEG@X, step:H@X, stairs:RISE,RUN,N@X, points:X,H;X,H;...")


def _numbers(text: str, count: int | None, field: str, spec: str) -> list[float]:
    try:
        values = [float(part) for part in text.split(",")]
    except ValueError:
        raise ConfigError(f"terrain {field} in {spec!r} must be numbers separated by ',' ({_FORMS})") from None
    if count is not None and len(values) != count:
        raise ConfigError(f"terrain {field} in {spec!r} must be {count} number(s), got {len(values)} ({_FORMS})")
    if not all(math.isfinite(v) for v in values):
        raise ConfigError(f"terrain {field} in {spec!r} must be finite, got {text!r}")
    return values


def _check(condition: bool, message: str) -> None:
    if not condition:
        raise ConfigError(message)


def profile_of(spec: str, points=()) -> tuple[np.ndarray, np.ndarray, float]:
    """(vertex x [m], vertex heights [m], slope after the last vertex [-]) of a spec
    (module docstring) or, with spec "flat" or "points", of TOML ``points``."""
    _check(isinstance(spec, str), f"terrain spec must be a string ({_FORMS}), got {spec!r}")
    kind, _, rest = spec.strip().partition(":")
    _check(kind in KINDS, f"terrain kind must be one of {', '.join(KINDS)} ({_FORMS}), got {kind!r} in {spec!r}")
    if points and kind not in ("flat", "points") or points and rest:
        raise ConfigError(f"terrain: give either a spec or points, not both (spec {spec!r})")
    if kind == "flat" and not points:
        _check(rest == "", f"terrain 'flat' takes no parameters, got {spec!r}")
        return np.zeros(1), np.zeros(1), 0.0
    if kind == "points" or points:
        if not points:
            _check(rest != "", f"terrain 'points' needs X,H;X,H;... , got {spec!r}")
            points = [_numbers(pair, 2, "point", spec) for pair in rest.split(";")]
        return _points_profile(points, spec)
    body, at, start = rest.partition("@")
    _check(at == "@", f"terrain {kind} needs '@X' (where it starts, m), got {spec!r} ({_FORMS})")
    (x0,) = _numbers(start, 1, "start X", spec)
    if kind == "slope":
        (degrees,) = _numbers(body, 1, "slope DEG", spec)
        _check(abs(degrees) <= MAX_SLOPE_DEG, f"terrain slope DEG must be in [-{MAX_SLOPE_DEG:g}, {MAX_SLOPE_DEG:g}] "
                                              f"degrees, got {degrees:g} in {spec!r}")
        return np.array([x0]), np.zeros(1), math.tan(math.radians(degrees))
    if kind == "step":
        (rise,) = _numbers(body, 1, "step H", spec)
        _check(0 < abs(rise) <= MAX_HEIGHT, f"terrain step H must be in [-{MAX_HEIGHT:g}, {MAX_HEIGHT:g}] m and not 0, "
                                            f"got {rise:g} in {spec!r}")
        return np.array([x0, x0]), np.array([0.0, rise]), 0.0
    rise, run, count = _numbers(body, 3, "stairs RISE,RUN,N", spec)
    _check(0 < abs(rise) and abs(rise) * count <= MAX_HEIGHT,
           f"terrain stairs RISE must be non-zero with |RISE| N <= {MAX_HEIGHT:g} m, got {rise:g} in {spec!r}")
    _check(run > 0, f"terrain stairs RUN must be > 0 m, got {run:g} in {spec!r}")
    _check(count == int(count) and 1 <= count <= MAX_STAIRS,
           f"terrain stairs N must be an integer in [1, {MAX_STAIRS}], got {count:g} in {spec!r}")
    k = np.arange(int(count))
    xs = np.repeat(x0 + k * run, 2)
    hs = np.column_stack((k * rise, (k + 1) * rise)).ravel()
    return xs, hs, 0.0


def _points_profile(points, spec: str):
    try:
        array = np.array(points, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"terrain points must be [x, height] pairs of numbers [m], got {points!r}") from None
    _check(array.ndim == 2 and array.shape[1] == 2 and len(array) >= 1,
           f"terrain points must be a list of [x, height] pairs [m], got {points!r}")
    _check(bool(np.all(np.isfinite(array))), f"terrain points must be finite, got {points!r}")
    _check(bool(np.all(np.diff(array[:, 0]) >= 0)), f"terrain points' x must be non-decreasing, got {array[:, 0].tolist()}")
    _check(bool(np.all(np.abs(array[:, 1]) <= MAX_HEIGHT)), f"terrain points' heights must be in [-{MAX_HEIGHT:g}, "
                                                            f"{MAX_HEIGHT:g}] m, got {array[:, 1].tolist()}")
    xs = array[:, 0]
    same = np.flatnonzero(np.diff(xs) == 0)
    _check(not np.any(np.diff(same) == 1), f"terrain points: at most two points at one x (an edge), got x = {xs.tolist()}")
    return xs, array[:, 1].copy(), 0.0


@dataclasses.dataclass(frozen=True)
class Terrain:
    """A ground profile (module docstring), its queries vectorised over x.

    Attributes:
        spec: one of the module docstring's forms, e.g. "stairs:0.05,0.30,5@1.0".
        points: the TOML form of ``points:``: ((x, height), ...) [m] (spec "flat" then).
    """

    spec: str = "flat"
    points: tuple = ()

    def __post_init__(self) -> None:
        points = tuple(tuple(float(c) if is_finite_number(c) else c for c in p) if isinstance(p, (list, tuple)) else p
                       for p in self.points) if isinstance(self.points, (list, tuple)) else self.points
        object.__setattr__(self, "points", points)
        if not isinstance(points, tuple):
            raise ConfigError(f"terrain points must be a list of [x, height] pairs [m], got {points!r}")
        profile_of(self.spec, self.points)  # validates

    @functools.cached_property
    def _profile(self):
        xs, hs, end_slope = profile_of(self.spec, self.points)
        # segment k runs from vertex k to k + 1; before vertex 0 flat, after the last end_slope
        widths = np.diff(xs)
        slopes = np.divide(np.diff(hs), widths, out=np.zeros_like(widths), where=widths > 0)
        return xs, hs, np.concatenate(([0.0], slopes, [end_slope]))

    @functools.cached_property
    def is_flat(self) -> bool:
        """The profile is 0 everywhere (then every query is the flat ground's, bit for bit)."""
        xs, hs, slopes = self._profile
        return not np.any(hs) and not np.any(slopes)

    def _segment(self, x):
        xs, _, _ = self._profile
        return np.searchsorted(xs, x, side="right")  # 0 before the first vertex

    def height(self, x):
        """Ground height [m] at world x [m] (a float, or an array of them)."""
        if self.is_flat:  # (the plant asks at every step: no search on the flat ground)
            return _zero_like(x)
        xs, hs, slopes = self._profile
        k = self._segment(x)
        base = np.maximum(k - 1, 0)
        value = np.where(k == 0, hs[0], hs[base] + slopes[k] * (np.asarray(x, float) - xs[base]))
        return float(value) if np.ndim(x) == 0 else value

    def slope(self, x):
        """d height / dx [-] at world x [m] (right-continuous at a kink; 0 on an edge's riser)."""
        if self.is_flat:
            return _zero_like(x)
        value = self._profile[2][self._segment(x)]
        return float(value) if np.ndim(x) == 0 else value

    @functools.cached_property
    def edges(self) -> np.ndarray:
        """(n, 3): x [m], height before, height after [m] of every vertical edge."""
        xs, hs, _ = self._profile
        k = np.flatnonzero((np.diff(xs) == 0) & (np.diff(hs) != 0))
        return np.column_stack((xs[k], hs[k], hs[k + 1])) if k.size else np.zeros((0, 3))

    def edge_under_sole(self, heel_x: float, foot_length: float) -> float | None:
        """The x [m] of an edge strictly between the heel at world x ``heel_x`` and the toe
        ``foot_length`` ahead, or None: a sole there does not lie on one level."""
        x = self.edges[:, 0]
        inside = x[(x > heel_x + 1e-9) & (x < heel_x + foot_length - 1e-9)]
        return float(inside[0]) if inside.size else None

    def outline(self, x_lo: float, x_hi: float) -> np.ndarray:
        """(n, 2): the ground between world x_lo < x_hi [m] as a polyline of (x, height) [m]:
        its ends, and every vertex strictly between them, an edge as two points at one x
        (height before, then after). Exact: the profile is linear between vertices."""
        if not x_lo < x_hi:
            raise ValueError(f"terrain outline needs x_lo < x_hi, got {x_lo!r}, {x_hi!r}")
        xs, hs, slopes = self._profile
        inside = (xs > x_lo) & (xs < x_hi)
        k = int(np.searchsorted(xs, x_hi, side="left"))  # the segment x_hi ends, from the left
        end = hs[0] if k == 0 else hs[k - 1] + slopes[k] * (x_hi - xs[k - 1])
        return np.vstack(([x_lo, self.height(x_lo)], np.column_stack((xs[inside], hs[inside])), [x_hi, end]))

    def toe_clearance(self, ankle_x, ankle_height, foot_length: float):
        """Least height [m] of a swing sole above the tops of the edges under it: the sole
        from the heel at the ankle (world ``ankle_x``, ``ankle_height`` [m], floats or
        arrays) to the toe ``foot_length`` ahead, parallel to the ground under the ankle;
        inf where no edge lies under it. Below 0 the toe stubs an edge."""
        ankle_x, ankle_height = np.broadcast_arrays(np.asarray(ankle_x, float), np.asarray(ankle_height, float))
        if not self.edges.size:
            return math.inf if ankle_x.ndim == 0 else np.full(ankle_x.shape, np.inf)
        edge_x, top = self.edges[:, 0], self.edges[:, 1:].max(axis=1)
        run = edge_x - ankle_x[..., None]
        under = (run > 1e-9) & (run < foot_length - 1e-9)
        sole = ankle_height[..., None] + np.asarray(self.slope(ankle_x))[..., None] * run
        value = np.where(under, sole - top, np.inf).min(axis=-1, initial=np.inf)
        return float(value) if value.ndim == 0 else value

    def swing_ground(self, x, foot_length: float, margin: float, ramp: float, lift: float, tilt: float = 0.0):
        """The ground the NMPC's swing rows read [m] at world x [m], its derivative [-] and its
        second derivative [1/m] (0 on a piecewise-linear ground but in the ramps).

        Where a sole with its heel at x would cross an edge, widened by ``margin`` [m] on
        both sides, the ground is the edge's top plus ``lift`` [m], so the swing foot passes
        over the edge with its toe clear and never comes down across it; that lifted ground
        falls forward by ``tilt`` [-] across the zone (from lift + tilt x its width at its
        back to lift at its front). Outside, the ground itself. Ramps of width ``ramp`` [m]
        (smoothstep) join the two, so that a linearisation sees an edge coming. On ground
        without edges: ``height``."""
        x = np.asarray(x, float)
        ground, slope = np.asarray(self.height(x), float), np.asarray(self.slope(x), float)
        value, derivative, curvature = ground, slope, np.zeros_like(ground)
        for edge_x, before, after in self.edges:
            low, high = edge_x - foot_length - margin, edge_x + margin
            weight, weight_dx, weight_dxx = _plateau(x, low, high, ramp)
            run = np.clip(high - x, 0.0, high - low)
            lifted = max(before, after) + lift + tilt * run - ground
            lifted_dx = np.where((x > low) & (x < high), -tilt, 0.0) - slope
            candidate = ground + weight * lifted
            candidate_dx = slope + weight_dx * lifted + weight * lifted_dx
            candidate_dxx = weight_dxx * lifted + 2 * weight_dx * lifted_dx
            higher = candidate > value
            value, derivative = np.where(higher, candidate, value), np.where(higher, candidate_dx, derivative)
            curvature = np.where(higher, candidate_dxx, curvature)
        if np.ndim(x) == 0:
            return float(value), float(derivative), float(curvature)
        return value, derivative, curvature

    def cap_ground(self, x, foot_length: float, margin: float, ramp: float):
        """The ground the swing cap h_m is measured from [m] at world x [m], its derivative
        [-] and second derivative [1/m]: ``swing_ground`` without lift or tilt, each edge's
        top over its landing zone (the NMPC's cap row and the summary's cap read it)."""
        return self.swing_ground(x, foot_length, margin, ramp, 0.0)

    def reachable_step(self, stance_ankle_x: float, step_limit: float, foot_length: float, margin: float,
                       ramp: float) -> float:
        """The step limit [m] shortened so that it ends where a landing is possible: if a
        heel at ``stance_ankle_x + step_limit`` would be in an edge's landing zone or one of
        its ramps (``swing_ground``: over the exit ramp the swing rows' floor is not yet down
        on the ground, so no touchdown there either), the limit moves back to before the
        zone's entry ramp; a foot that may not go past the zone's far side must come down
        before it."""
        reach = stance_ankle_x + step_limit
        for edge_x in self.edges[::-1, 0]:  # the farthest first: moving back may enter the next one
            low, high = edge_x - foot_length - margin - ramp, edge_x + margin + ramp
            if low < reach < high:
                reach = low
                step_limit = reach - stance_ankle_x
        return step_limit

    def clearance(self, stance_ankle_x: float, x, height):
        """Height above the ground under them [m] of points (x, height) given relative to
        the stance ankle (which rests on the ground at world x = ``stance_ankle_x`` [m]),
        floats or arrays, and its derivative w.r.t. x [-] (w.r.t. height it is 1)."""
        world_x = stance_ankle_x + np.asarray(x, float)
        value = self.height(stance_ankle_x) + height - self.height(world_x)
        return value, -np.asarray(self.slope(world_x))

    def mean_height(self, x, window: float):
        """The ground's mean height over [x - window/2, x + window/2] [m] at world x [m],
        and its derivative w.r.t. x [-]: a ground that varies smoothly with x (the ground
        under the hip that the hip band is measured from)."""
        x = np.asarray(x, float)
        low, high = x - 0.5 * window, x + 0.5 * window
        return (self._integral(high) - self._integral(low)) / window, (self.height(high) - self.height(low)) / window

    @functools.cached_property
    def _vertex_integrals(self) -> np.ndarray:
        """int_{xs[0]}^{xs[k]} height [m^2] at every vertex k: the segments' trapezoids summed."""
        xs, hs, slopes = self._profile
        widths = np.diff(xs)
        return np.concatenate(([0.0], np.cumsum(widths * (hs[:-1] + 0.5 * slopes[1:-1] * widths))))

    def _integral(self, x):
        """int_0^x height [m^2] (exact: the profile is piecewise linear)."""
        xs, hs, slopes = self._profile
        at_vertex = self._vertex_integrals
        k = self._segment(x)
        base = np.maximum(k - 1, 0)
        run = x - xs[base]
        after = at_vertex[base] + run * (hs[base] + 0.5 * slopes[k] * run)
        before = (x - xs[0]) * hs[0]
        return np.where(k == 0, before, after) + xs[0] * hs[0]


def _zero_like(x):
    """0.0 for a float x, zeros of its shape for an array: the flat ground's answer."""
    return 0.0 if np.ndim(x) == 0 else np.zeros(np.shape(x))


def _plateau(x, low: float, high: float, ramp: float):
    """1 on [low, high], 0 beyond ``ramp`` [m] of it, smoothstep in between; d/dx, d2/dx2."""
    distance = np.maximum(low - x, x - high)  # > 0 outside the plateau
    u = np.clip(1.0 - distance / ramp, 0.0, 1.0)
    inside_ramp = (distance > 0) & (distance < ramp)
    sign = np.where(x < low, 1.0, -1.0)  # the weight rises towards the plateau
    return (u * u * (3 - 2 * u), np.where(inside_ramp, 6 * u * (1 - u) * sign / ramp, 0.0),
            np.where(inside_ramp, (6 - 12 * u) / ramp**2, 0.0))


FLAT = Terrain()
