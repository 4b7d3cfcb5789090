"""The field a sprayer drives over: cross-slope along the travel distance, the route (speed, turns),
soil undulations along parallel lines (wheel tracks, ground under each sensor and boom tip) and an
optional crop canopy. Pure and seeded: every random profile comes from a numpy Generator passed in.

Geometry (REP 103, the vertical plane across the direction of travel): y to the left, z up. The
ground under lateral position y at travel distance s is

    z(y, s) = y · tan β(s) + z_line(s)

with β the field's cross-slope (positive: the left side higher) and z_line the undulation of the
line nearest to y.

Cross-slope. A hillside of gradient β_h(s) (the slope profile, knots along the distance, linear
ramps between them) crossed at heading ψ from its contour line has the cross-slope
β = atan(tan β_h · cos ψ). Driving along the contour ψ = 0; a headland turn sweeps ψ from 0 to π and
the tractor comes back on the opposite cross-slope -β_h: the case the reference paper names hard for
a 70 W actuator. The longitudinal pitch, tan β_h · sin ψ, is not modelled (the model is planar).

Turns follow a clothoid-like curvature: it ramps linearly from 0 to ±1/R over `transition` metres,
holds, and ramps back, so the lateral (centripetal) acceleration v²κ has no step.

Undulations: ISO 8608 displacement spectrum (one-sided, in m³ = m²/(cycle/m))

    G_d(n) = G_d(n0) · (n / n0)^(-w),  n0 = 0.1 cycle/m, w = 2 (the standard's waviness),

band-limited to [n_min, n_max], with the classes' geometric-mean G_d(n0) (A 16e-6 ... H 262144e-6).
Different lines are partially coherent: the coherence of two lines Δy apart at spatial frequency n is
γ(n, Δy) = exp(-κ · n · |Δy|) (long waves are shared, short waves independent). Because this kernel
is exponential in y, the lines sorted by y form a Markov chain in each frequency bin, which is how
they are generated (no matrix factorisation). κ is an assumption: κ = 3 gives a coherence of 1/2 at
n · Δy ≈ 0.23, for a 1.8 m track at a 7.8 m wavelength, of the order reported for wheel tracks.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import fft
from scipy.signal import lfilter

from boom_slope.params import ParameterError, ParamSpec
from boom_slope.sim.spec import build, float_list

# ISO 8608:2016 Table F.3, geometric mean of each class's G_d(n0) [m³]
ISO8608_CLASSES = {
    "A": 16e-6, "B": 64e-6, "C": 256e-6, "D": 1024e-6,
    "E": 4096e-6, "F": 16384e-6, "G": 65536e-6, "H": 262144e-6,
}
ISO8608_N0 = 0.1  # cycle/m, the standard's reference spatial frequency
KMH = 1.0 / 3.6  # m/s per km/h
MIN_DRIVING_SPEED = 5.0 * KMH
MAX_DRIVING_SPEED = 30.0 * KMH
MAX_SLOPE = math.radians(25.0)  # beyond this a tractor does not work across a slope


@dataclass(frozen=True)
class Roughness:
    """Soil undulations along each line: an ISO 8608 class (or 'none') and its band."""

    iso_class: str = "C"
    waviness: float = 2.0
    min_spatial_frequency: float = 0.05
    max_spatial_frequency: float = 5.0
    coherence_decay: float = 3.0
    spacing: float = 0.05

    SPECS = (
        ParamSpec("iso_class", "C", "ISO 8608 roughness class of the soil, or 'none' for a smooth field",
                  choices=(*ISO8608_CLASSES, "none")),
        ParamSpec("waviness", 2.0, "exponent w of the spectrum G_d(n0)(n/n0)^-w (ISO 8608: 2)", "",
                  0.5, 4.0),
        ParamSpec("min_spatial_frequency", 0.05,
                  "lowest spatial frequency of the undulations (longer waves belong to the slope "
                  "profile)", "cycle/m", 0.001, 1.0),
        ParamSpec("max_spatial_frequency", 5.0, "highest spatial frequency generated", "cycle/m",
                  0.1, 50.0),
        ParamSpec("coherence_decay", 3.0, "kappa in the lateral coherence exp(-kappa n |dy|)", "",
                  0.0, 100.0),
        ParamSpec("spacing", 0.05, "grid spacing of the generated profiles along the distance", "m",
                  0.001, 0.5),
    )

    @classmethod
    def from_mapping(cls, values, path: str = "roughness") -> Roughness:
        r = build(cls, cls.SPECS, values, path)
        if r.min_spatial_frequency >= r.max_spatial_frequency:
            raise ParameterError(f"{path}.min_spatial_frequency",
                                 f"{r.min_spatial_frequency!r} must be below max_spatial_frequency "
                                 f"{r.max_spatial_frequency!r}")
        if r.max_spatial_frequency > 0.5 / r.spacing:
            raise ParameterError(f"{path}.max_spatial_frequency",
                                 f"{r.max_spatial_frequency!r} cycle/m is above the grid's Nyquist "
                                 f"frequency 1/(2 spacing) = {0.5 / r.spacing:g} cycle/m")
        return r

    @property
    def reference_psd(self) -> float:
        """G_d(n0) [m³]; zero for a smooth field."""
        return 0.0 if self.iso_class == "none" else ISO8608_CLASSES[self.iso_class]

    def psd(self, n) -> np.ndarray:
        """One-sided displacement PSD G_d(n) [m³] at spatial frequencies n [cycle/m] (0 outside the band)."""
        n = np.asarray(n, dtype=float)
        inside = (n >= self.min_spatial_frequency) & (n <= self.max_spatial_frequency)
        with np.errstate(divide="ignore"):
            g = self.reference_psd * (np.where(inside, n, 1.0) / ISO8608_N0) ** (-self.waviness)
        return np.where(inside, g, 0.0)

    def variance(self) -> float:
        """∫ G_d(n) dn over the band, in closed form [m²]."""
        g0, w, lo, hi = self.reference_psd, self.waviness, self.min_spatial_frequency, self.max_spatial_frequency
        if abs(w - 1.0) < 1e-12:
            return g0 * ISO8608_N0 * math.log(hi / lo)
        return g0 * ISO8608_N0 ** w * (hi ** (1.0 - w) - lo ** (1.0 - w)) / (1.0 - w)

    def coherence(self, n, dy: float) -> np.ndarray:
        return np.exp(-self.coherence_decay * np.asarray(n, dtype=float) * abs(dy))

    def lines(self, lateral: np.ndarray, length: float, rng: np.random.Generator,
              added: tuple[tuple[float, np.random.Generator], ...] = ()) -> tuple[np.ndarray, np.ndarray]:
        """Undulation heights of lines at lateral positions `lateral` [m] over distances 0..length.

        `added`: more lines, (lateral position, its own Generator) each, drawn from the joint law
        given the `lateral` lines (which come out bit for bit as without them): a height sensor
        added between two others sees the same field they do.

        Returns (s, z): the distance grid (spacing `spacing`) and z[k] for line k [m], the added
        lines after the `lateral` ones."""
        lateral = np.asarray(lateral, dtype=float).ravel()
        n_points = math.ceil(length / self.spacing) + 2
        n_fft = fft.next_fast_len(n_points, real=True)
        s = np.arange(n_points) * self.spacing
        if self.reference_psd == 0.0:
            return s, np.zeros((lateral.size + len(added), n_points))
        dn = 1.0 / (n_fft * self.spacing)
        n = np.arange(n_fft // 2 + 1) * dn
        sigma = np.sqrt(self.psd(n) * dn / 4.0)
        sigma[0] = sigma[-1] = 0.0  # no mean, no Nyquist term
        order = np.argsort(lateral, kind="stable")
        coeffs = np.empty((lateral.size, n.size), dtype=complex)
        previous = None
        for rank, k in enumerate(order):
            white = rng.standard_normal(n.size) + 1j * rng.standard_normal(n.size)
            if rank == 0:
                c = white
            else:
                r = self.coherence(n, lateral[k] - lateral[order[rank - 1]])
                c = r * previous + np.sqrt(1.0 - r * r) * white
            coeffs[k] = c
            previous = c
        z = fft.irfft(coeffs * (sigma * n_fft), n=n_fft, axis=1)[:, :n_points]
        if not added:
            return s, z
        extra = self._bridge(n, lateral, coeffs, added)
        return s, np.vstack([z, fft.irfft(extra * (sigma * n_fft), n=n_fft, axis=1)[:, :n_points]])

    def _bridge(self, n: np.ndarray, lateral: np.ndarray, coeffs: np.ndarray,
                added: tuple[tuple[float, np.random.Generator], ...]) -> np.ndarray:
        """Coefficients of the added lines given the others'. In each frequency bin the lines sorted
        by y are a stationary Gauss-Markov chain of correlation r(dy) = coherence(n, dy), so a line at
        y between its nearest neighbours a (below) and b (above) depends on them only:
            mean = (r_a (1 - r_b^2) c_a + r_b (1 - r_a^2) c_b) / (1 - r_a^2 r_b^2),
            var  = (1 - r_a^2) (1 - r_b^2) / (1 - r_a^2 r_b^2)
        (r_a = r(y - y_a), r_b = r(y_b - y)); with one neighbour only, the chain's own step. The added
        lines are drawn in ascending y, each given the lines below it drawn so far and the nearest
        given line above: the chain's joint law exactly."""
        known = [(float(y), coeffs[k]) for k, y in enumerate(lateral)]
        out = np.empty((len(added), n.size), dtype=complex)
        for index in sorted(range(len(added)), key=lambda i: added[i][0]):
            y, rng = float(added[index][0]), added[index][1]
            white = rng.standard_normal(n.size) + 1j * rng.standard_normal(n.size)
            below = max((p for p in known if p[0] <= y), key=lambda p: p[0], default=None)
            above = min((p for p in known[:lateral.size] if p[0] > y), key=lambda p: p[0], default=None)
            if below is None and above is None:
                c = white
            elif below is None or above is None:
                y0, c0 = below if below is not None else above
                r = self.coherence(n, y - y0)
                c = r * c0 + np.sqrt(1.0 - r * r) * white
            else:
                ra, rb = self.coherence(n, y - below[0]), self.coherence(n, above[0] - y)
                denominator = 1.0 - ra * ra * rb * rb
                safe = np.where(denominator > 0.0, denominator, 1.0)
                mean = np.where(denominator > 0.0, (ra * (1.0 - rb * rb) * below[1] + rb * (1.0 - ra * ra) * above[1])
                                / safe, below[1])
                var = np.where(denominator > 0.0, (1.0 - ra * ra) * (1.0 - rb * rb) / safe, 0.0)
                c = mean + np.sqrt(np.maximum(var, 0.0)) * white
            out[index] = c
            known.append((y, c))
        return out


@dataclass(frozen=True)
class SlopeProfile:
    """The hillside's gradient across the contour line at knots along the distance, linear between
    them and constant beyond the ends (e.g. 0 -> 8° over 10 m: distance [20, 30], slope [0, 0.1396])."""

    distance: tuple[float, ...] = (0.0,)
    slope: tuple[float, ...] = (0.0,)

    @classmethod
    def from_mapping(cls, values, path: str = "slope") -> SlopeProfile:
        values = dict(values or {})
        unknown = set(values) - {"distance", "slope"}
        if unknown:
            raise ParameterError(f"{path}.{sorted(unknown)[0]}", "unknown key; known: distance, slope")
        distance = float_list(f"{path}.distance", values.get("distance", [0.0]), minimum=0.0, increasing=True,
                              unit="m")
        slope = float_list(f"{path}.slope", values.get("slope", [0.0]), -MAX_SLOPE, MAX_SLOPE,
                           length=len(distance), unit="rad", scale=(180.0 / math.pi, "°"))
        return cls(distance, slope)

    def at(self, s) -> np.ndarray:
        return np.interp(s, self.distance, self.slope)


@dataclass(frozen=True)
class Route:
    """Speed over time (knots, linear between; one value = constant) and turns along the distance.

    A turn starts at `turn_start` [m] with radius `turn_radius` [m] and sweeps `turn_angle` [rad]
    (positive = to the left; π is a U-turn onto the opposite slope)."""

    speed: tuple[float, ...] = (12.0 * KMH,)
    speed_time: tuple[float, ...] = (0.0,)
    turn_start: tuple[float, ...] = ()
    turn_radius: tuple[float, ...] = ()
    turn_angle: tuple[float, ...] = ()
    turn_transition: float = 3.0

    @classmethod
    def from_mapping(cls, values, path: str = "route") -> Route:
        values = dict(values or {})
        known = {"speed", "speed_time", "turn_start", "turn_radius", "turn_angle", "turn_transition"}
        unknown = set(values) - known
        if unknown:
            raise ParameterError(f"{path}.{sorted(unknown)[0]}", f"unknown key; known: {', '.join(sorted(known))}")
        speed = float_list(f"{path}.speed", values.get("speed", [12.0 * KMH]), MIN_DRIVING_SPEED,
                           MAX_DRIVING_SPEED, unit="m/s", scale=(1.0 / KMH, "km/h"))
        speed_time = float_list(f"{path}.speed_time", values.get("speed_time", [0.0] if len(speed) == 1 else None),
                                minimum=0.0, increasing=True, length=len(speed), unit="s")
        starts = values.get("turn_start", [])
        if starts:
            turn_start = float_list(f"{path}.turn_start", starts, minimum=0.0, increasing=True, unit="m")
            turn_radius = float_list(f"{path}.turn_radius", values.get("turn_radius"), 2.0, 200.0,
                                     length=len(turn_start), unit="m")
            turn_angle = float_list(f"{path}.turn_angle", values.get("turn_angle"), -2 * math.pi, 2 * math.pi,
                                    length=len(turn_start), unit="rad", scale=(180.0 / math.pi, "°"))
        else:
            turn_start = turn_radius = turn_angle = ()
        transition = values.get("turn_transition", 3.0)
        if isinstance(transition, bool) or not isinstance(transition, (int, float)) or not 0.0 <= transition <= 50.0:
            raise ParameterError(f"{path}.turn_transition", f"{transition!r} is not in [0, 50] m")
        route = cls(speed, speed_time, turn_start, turn_radius, turn_angle, float(transition))
        route._check_turns(path)
        return route

    def _check_turns(self, path: str) -> None:
        ends = [s + abs(a) * r + self.turn_transition for s, r, a in
                zip(self.turn_start, self.turn_radius, self.turn_angle)]
        for i in range(1, len(ends)):
            if self.turn_start[i] < ends[i - 1]:
                raise ParameterError(f"{path}.turn_start", f"turn {i} starts at {self.turn_start[i]!r} m, "
                                     f"before turn {i - 1} ends at {ends[i - 1]:.1f} m")

    def speed_at(self, t) -> np.ndarray:
        return np.interp(t, self.speed_time, self.speed)

    def distance(self, t: np.ndarray) -> np.ndarray:
        """Travelled distance at times t (t[0] = 0), the speed's trapezoidal integral (exact for
        piecewise-linear speed when the knots are on the grid)."""
        v = self.speed_at(t)
        s = np.zeros_like(t, dtype=float)
        s[1:] = np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))
        return s

    def curvature(self, s) -> np.ndarray:
        """Path curvature [1/m] (positive: turning left) at distances s."""
        s = np.asarray(s, dtype=float)
        kappa = np.zeros_like(s)
        ramp = self.turn_transition
        for start, radius, angle in zip(self.turn_start, self.turn_radius, self.turn_angle):
            sign = 1.0 if angle >= 0 else -1.0
            k_max = 1.0 / radius
            # the arc length that sweeps |angle| with a linear ramp in and out: L_hold + ramp
            length_hold = max(abs(angle) * radius - ramp, 0.0)
            k_peak = k_max if length_hold > 0 else abs(angle) / ramp
            knots = [start, start + ramp, start + ramp + length_hold, start + 2 * ramp + length_hold]
            kappa += sign * np.interp(s, knots, [0.0, k_peak, k_peak, 0.0], left=0.0, right=0.0)
        return kappa


@dataclass(frozen=True)
class Canopy:
    """An optional crop canopy: its top `height` above the soil, varying along each line as a
    first-order Gauss-Markov process (std `height_std`, correlation length `correlation_length`;
    spectrum 2σ²ℓ / (1 + (2π n ℓ)²)), seen by an ultrasonic ping with probability `echo_probability`
    (the rest pass through gaps to the soil)."""

    height: float = 0.0
    height_std: float = 0.0
    correlation_length: float = 2.0
    echo_probability: float = 0.8

    SPECS = (
        ParamSpec("height", 0.0, "mean height of the canopy top above the soil (0: bare soil)", "m", 0.0, 2.0),
        ParamSpec("height_std", 0.0, "standard deviation of the canopy top height", "m", 0.0, 0.5),
        ParamSpec("correlation_length", 2.0, "correlation length of the canopy height along the line", "m",
                  0.05, 100.0),
        ParamSpec("echo_probability", 0.8, "probability that a ping returns from the canopy top", "", 0.0, 1.0),
    )

    @classmethod
    def from_mapping(cls, values, path: str = "canopy") -> Canopy:
        return build(cls, cls.SPECS, values, path)

    @property
    def present(self) -> bool:
        return self.height > 0.0

    def lines(self, n_lines: int, n_points: int, spacing: float, rng: np.random.Generator) -> np.ndarray:
        """Canopy top heights above the soil for `n_lines` lines on a grid of `spacing` [m]."""
        if not self.present:
            return np.zeros((n_lines, n_points))
        a = math.exp(-spacing / self.correlation_length)
        white = rng.standard_normal((n_lines, n_points)) * self.height_std * math.sqrt(1.0 - a * a)
        white[:, 0] = rng.standard_normal(n_lines) * self.height_std  # start in the stationary law
        return self.height + lfilter([1.0], [1.0, -a], white, axis=1)


@dataclass(frozen=True)
class Field:
    slope: SlopeProfile
    route: Route
    roughness: Roughness
    canopy: Canopy

    @classmethod
    def from_mapping(cls, values, path: str = "field") -> Field:
        values = dict(values or {})
        known = {"slope", "route", "roughness", "canopy"}
        unknown = set(values) - known
        if unknown:
            raise ParameterError(f"{path}.{sorted(unknown)[0]}", f"unknown key; known: {', '.join(sorted(known))}")
        return cls(SlopeProfile.from_mapping(values.get("slope"), f"{path}.slope"),
                   Route.from_mapping(values.get("route"), f"{path}.route"),
                   Roughness.from_mapping(values.get("roughness"), f"{path}.roughness"),
                   Canopy.from_mapping(values.get("canopy"), f"{path}.canopy"))

    def kinematics(self, t: np.ndarray) -> dict[str, np.ndarray]:
        """Distance, speed, heading from the contour, cross-slope and lateral (centripetal)
        acceleration of the tractor at times t."""
        s = self.route.distance(t)
        v = self.route.speed_at(t)
        # heading: ∫ κ ds on a fine distance grid, then sampled
        s_grid = np.linspace(0.0, max(float(s[-1]), 1.0), max(int(s[-1] / 0.05), 2) + 1)
        kappa_grid = self.route.curvature(s_grid)
        psi_grid = np.zeros_like(s_grid)
        psi_grid[1:] = np.cumsum(0.5 * (kappa_grid[1:] + kappa_grid[:-1]) * np.diff(s_grid))
        psi = np.interp(s, s_grid, psi_grid)
        kappa = self.route.curvature(s)
        hill = self.slope.at(s)
        cross = np.arctan(np.tan(hill) * np.cos(psi))
        return {"distance": s, "speed": v, "heading": psi, "cross_slope": cross, "lateral_acceleration": v * v * kappa}
