"""A Bayesian map of "oil here" from PAH fluorescence readings on a local grid.

Model (documented for users in apps/pProbMapper/README.md):

* Background: outside the plume a reading is ``N(mu, sigma)``. ``mu`` is the median and
  ``sigma`` 1.4826 x the median absolute deviation of the readings, after readings more than
  3 sigma above the level are set aside, repeatedly (a plume only adds fluorescence, so its
  readings are the high tail). The search phase is a wide pre-planned pattern, mostly
  over background, so its readings are used when there are enough of them; the surveys are
  centred on the plume and would bias the estimate.
* Plume: inside the plume the reading is the background shifted up by ``k`` noise levels,
  ``N(mu + k sigma, sigma)``. The log likelihood ratio of one reading with ``z = (x - mu) / sigma``
  is then ``k z - k^2 / 2``: readings above ``mu + k sigma / 2`` are evidence for oil, readings
  below are evidence against it, and the evidence grows linearly (not quadratically) with the
  excess, so a single spike cannot outweigh a consistent patch.
* Each cell adds up the log likelihood ratios of its readings (readings treated as
  independent given the cell's state).
* Spatial smoothing: a plume is coherent over metres, so a reading is also (weaker) evidence
  about the cells around it: the evidence and the reading counts are convolved with a Gaussian
  of standard deviation ``smoothing_m`` whose peak weight is 1 (a reading counts fully in its
  own cell, with weight ``exp(-d^2 / 2 s^2)`` in a cell ``d`` metres away). Cells between survey
  lines receive evidence from both sides; an isolated spike is outvoted by its neighbours.
* Correlated readings: successive readings are far from independent (sensor response time,
  one patch crossed for several seconds), and summing hundreds of them would make every
  visited cell certain and rank cells by how often they were visited. So a cell holds at most
  ``max_effective_readings`` readings' worth of evidence: its log-odds change is the weighted
  mean log likelihood ratio of the readings around it times ``min(weighted count, cap)``.
  Well-sampled cells are then ranked by their mean excess, i.e. the concentration.
* Posterior: ``log_odds = logit(prior) + mean_llr * min(count, cap)``, ``P = logistic(log_odds)``.

The sample waypoint is the centre of the cell with the highest log-odds, if its probability
reaches ``min_probability``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from auvplume.tunable import check_tunables, tunable

MAD_TO_SIGMA = 1.4826  # sigma of a normal distribution per unit of median absolute deviation

SEARCH = "search"
SURVEY = "survey"
PHASES = (SEARCH, SURVEY)
SAMPLE_FROM = {"all": None, SURVEY: SURVEY}  # MapConfig.sample_from -> the phase pah_readings takes (None: both)


@dataclass(frozen=True)
class MapConfig:
    """Parameters of the probability map (the ProcessConfig block of pProbMapper)."""

    cell_size_m: float = 5.0
    plume_shift_sigmas: float = 3.0
    prior_probability: float = 0.01
    min_probability: float = 0.9
    smoothing_m: float = 5.0
    min_noise: float = tunable(0.01, "Lower bound of the background noise estimate, QSU", lo=1e-12)
    min_background_readings: int = tunable(20, "Search readings needed to estimate the background noise "
                                           "from the search alone (else all readings are used)", lo=1)
    max_effective_readings: float = 10.0
    sample_from: str = tunable("all", "Which PAH readings the sample waypoint is estimated from: all "
                               "(search and survey, the thesis) or survey (a fleet's vehicle: its box's "
                               "edges may hold a neighbour's plume, its survey only the plume it claimed)",
                               choices=tuple(SAMPLE_FROM))

    @property
    def sample_phase(self) -> str | None:
        """The phase whose readings place the sample waypoint (``pah_readings``'s; None: both)."""
        return SAMPLE_FROM[self.sample_from]

    def __post_init__(self) -> None:
        check_tunables(self)
        check_all([
            (self.cell_size_m > 0, "cell_size_m must be > 0"),
            (self.plume_shift_sigmas > 0, "plume_shift_sigmas must be > 0"),
            (0 < self.prior_probability < 1, "prior_probability must be in (0, 1)"),
            (0 < self.min_probability < 1, "min_probability must be in (0, 1)"),
            (self.smoothing_m >= 0, "smoothing_m must be >= 0"),
            (self.max_effective_readings > 0, "max_effective_readings must be > 0"),
        ])


def check_all(checks: list[tuple[bool, str]]) -> None:
    """ValueError with the message of the first check that fails (a config's field checks)."""
    for ok, message in checks:
        if not ok:
            raise ValueError(message)


@dataclass(frozen=True)
class Reading:
    x: float
    y: float
    value: float
    phase: str
    time: float = math.nan  # when it was taken (MOOS time, s): the sensor's lag is undone in time order


@dataclass(frozen=True)
class Background:
    level: float  # mu, QSU
    noise: float  # sigma, QSU (never below MapConfig.min_noise)
    count: int  # readings it was estimated from
    phase: str  # "search" or "all"


def logit(p: float) -> float:
    return math.log(p / (1.0 - p))


def logistic(log_odds: np.ndarray) -> np.ndarray:
    """1 / (1 + exp(-x)) without overflow warnings for large |x|."""
    return 0.5 * (1.0 + np.tanh(0.5 * np.asarray(log_odds, dtype=float)))


def estimate_background(values: np.ndarray, min_noise: float, clip_sigmas: float = 3.0,
                        max_rounds: int = 20) -> tuple[float, float]:
    """Median and MAD-based standard deviation of the background readings.

    Readings more than ``clip_sigmas`` above the current level are set aside and the estimate
    repeated until nothing more is set aside: a plume only ever adds fluorescence, and a search
    line that runs along a plume's downstream tail would otherwise inflate the noise estimate
    and hide the plume's own peak.
    """
    values = np.asarray(values, dtype=float)
    kept = values
    for _ in range(max_rounds):
        level = float(np.median(kept))
        noise = max(MAD_TO_SIGMA * float(np.median(np.abs(kept - level))), min_noise)
        clipped = kept[kept <= level + clip_sigmas * noise]
        if len(clipped) == len(kept) or len(clipped) < 2:
            break
        kept = clipped
    return level, noise


def reading_log_likelihood_ratio(z: np.ndarray, shift_sigmas: float) -> np.ndarray:
    """log p(x | plume) / p(x | background) for standardised readings z (shifted-normal plume)."""
    return shift_sigmas * np.asarray(z, dtype=float) - 0.5 * shift_sigmas**2


def smoothing_kernel(smoothing_m: float, cell_size_m: float) -> np.ndarray:
    """1-D Gaussian weights per cell offset, peak 1, out to 3 standard deviations."""
    if smoothing_m <= 0:
        return np.ones(1)
    reach = int(math.ceil(3.0 * smoothing_m / cell_size_m))
    offsets = np.arange(-reach, reach + 1) * cell_size_m
    return np.exp(-0.5 * (offsets / smoothing_m) ** 2)


@dataclass
class MapResult:
    """The map on a grid aligned to the local origin: cell (row, col) spans
    x in [x0 + col * cell, x0 + (col + 1) * cell), y likewise with rows (row 0 = southmost)."""

    x0: float
    y0: float
    cell_size_m: float
    counts: np.ndarray  # int, readings per cell
    mean_pah: np.ndarray  # QSU, NaN where no reading
    mean_cdom: np.ndarray  # QSU, NaN where no reading
    evidence: np.ndarray  # summed log likelihood ratios per cell, before smoothing and cap
    log_odds: np.ndarray  # posterior log-odds after smoothing
    probability: np.ndarray  # logistic(log_odds)
    background: Background

    @property
    def shape(self) -> tuple[int, int]:
        return self.counts.shape

    def cell_centre(self, row: int, col: int) -> tuple[float, float]:
        return (self.x0 + (col + 0.5) * self.cell_size_m, self.y0 + (row + 0.5) * self.cell_size_m)

    def best_cell(self) -> tuple[int, int]:
        """(row, col) of the highest log-odds (log-odds keep ranking where P rounds to 1)."""
        row, col = np.unravel_index(int(np.argmax(self.log_odds)), self.log_odds.shape)
        return int(row), int(col)

    def most_probable(self, min_probability: float) -> tuple[float, float, float] | None:
        """(x, y, P) of the most probable cell's centre, or None when P < min_probability."""
        row, col = self.best_cell()
        probability = float(self.probability[row, col])
        if probability < min_probability:
            return None
        x, y = self.cell_centre(row, col)
        return x, y, probability


class FluorescenceMap:
    """Accumulates quality-checked readings and computes the probability map on demand.

    Readings are kept (a mission has at most tens of thousands), so the background and every
    cell's evidence are always computed from all of them with the final background estimate.
    """

    def __init__(self, config: MapConfig | None = None):
        self.config = config or MapConfig()
        self._pah: list[Reading] = []
        self._cdom: list[Reading] = []

    @property
    def num_readings(self) -> int:
        return len(self._pah)

    def count(self, phase: str) -> int:
        return sum(1 for r in self._pah if r.phase == phase)

    def add_pah(self, x: float, y: float, value: float, phase: str, time: float = math.nan) -> None:
        self._pah.append(self._checked(x, y, value, phase, time))

    def add_cdom(self, x: float, y: float, value: float, phase: str) -> None:
        """CDOM is mapped and exported beside PAH but not used for the probability: it
        measures dissolved organic matter in general, not oil."""
        self._cdom.append(self._checked(x, y, value, phase))

    @staticmethod
    def _checked(x: float, y: float, value: float, phase: str, time: float = math.nan) -> Reading:
        if phase not in PHASES:
            raise ValueError(f"phase must be one of {PHASES}, got {phase!r}")
        if not all(math.isfinite(v) for v in (x, y, value)):
            raise ValueError(f"reading with non-finite values x={x} y={y} value={value}")
        return Reading(float(x), float(y), float(value), phase, float(time))

    def _of_phase(self, phase: str | None) -> list[Reading]:
        return self._pah if phase is None else [r for r in self._pah if r.phase == phase]

    def pah_readings(self, phase: str | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Positions (n, 2) and values (n,) of the PAH readings of a phase (default: both)."""
        readings = self._of_phase(phase)
        xy = np.array([(r.x, r.y) for r in readings], dtype=float).reshape(-1, 2)
        return xy, np.array([r.value for r in readings], dtype=float)

    def pah_times(self, phase: str | None = None) -> np.ndarray:
        """When each PAH reading was taken (NaN where not given), in the order of pah_readings."""
        return np.array([r.time for r in self._of_phase(phase)], dtype=float)

    def background(self) -> Background | None:
        if not self._pah:
            return None
        search = np.array([r.value for r in self._pah if r.phase == SEARCH])
        if len(search) >= self.config.min_background_readings:
            values, phase = search, SEARCH
        else:
            values, phase = np.array([r.value for r in self._pah]), "all"
        level, noise = estimate_background(values, self.config.min_noise)
        return Background(level, noise, len(values), phase)

    def compute(self) -> MapResult | None:
        """The probability map, or None before the first PAH reading."""
        background = self.background()
        if background is None:
            return None
        cfg = self.config
        cell = cfg.cell_size_m
        kernel = smoothing_kernel(cfg.smoothing_m, cell)
        pad = len(kernel) // 2
        xy = np.array([(r.x, r.y) for r in self._pah])
        values = np.array([r.value for r in self._pah])
        cdom_xy = np.array([(r.x, r.y) for r in self._cdom]).reshape(-1, 2)
        cells = np.floor(xy / cell).astype(np.int64)
        cdom_cells = np.floor(cdom_xy / cell).astype(np.int64)
        low = cells.min(axis=0) - pad
        high = cells.max(axis=0) + pad
        cols, rows = (high - low + 1).tolist()
        shape = (rows, cols)

        def cell_index(c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return c[:, 1] - low[1], c[:, 0] - low[0]

        counts = np.zeros(shape, dtype=np.int64)
        np.add.at(counts, cell_index(cells), 1)
        z = (values - background.level) / background.noise
        evidence = np.zeros(shape)
        np.add.at(evidence, cell_index(cells), reading_log_likelihood_ratio(z, cfg.plume_shift_sigmas))
        mean_pah = _cell_mean(shape, cell_index(cells), values, counts)

        inside = np.all((cdom_cells >= low) & (cdom_cells <= high), axis=1)
        cdom_index = cell_index(cdom_cells[inside])
        cdom_counts = np.zeros(shape, dtype=np.int64)
        np.add.at(cdom_counts, cdom_index, 1)
        cdom_values = np.array([r.value for r in self._cdom])[inside] if self._cdom else np.zeros(0)
        mean_cdom = _cell_mean(shape, cdom_index, cdom_values, cdom_counts)

        weighted_evidence = _spread(evidence, kernel)
        weighted_count = _spread(counts.astype(float), kernel)
        reached = weighted_count > 1e-9
        mean_llr = np.divide(weighted_evidence, weighted_count, out=np.zeros(shape), where=reached)
        effective = np.minimum(weighted_count, cfg.max_effective_readings)
        log_odds = logit(cfg.prior_probability) + np.where(reached, mean_llr * effective, 0.0)
        return MapResult(
            x0=float(low[0] * cell),
            y0=float(low[1] * cell),
            cell_size_m=cell,
            counts=counts,
            mean_pah=mean_pah,
            mean_cdom=mean_cdom,
            evidence=evidence,
            log_odds=log_odds,
            probability=logistic(log_odds),
            background=background,
        )


def _spread(grid: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """Share every cell's value with its neighbours by the separable peak-1 kernel."""
    if len(kernel) == 1:
        return grid.copy()
    return cv2.sepFilter2D(grid, cv2.CV_64F, kernel, kernel, borderType=cv2.BORDER_CONSTANT)


def _cell_mean(shape, index, values, counts) -> np.ndarray:
    sums = np.zeros(shape)
    np.add.at(sums, index, values)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)
