"""The fluorescence probability map (pProbMapper's core): readings in, "oil here" probabilities out."""
from auvplume.probmap.export import render, save_csv, save_png
from auvplume.probmap.model import (
    PHASES,
    SEARCH,
    SURVEY,
    Background,
    FluorescenceMap,
    MapConfig,
    MapResult,
    Reading,
    estimate_background,
    logistic,
    logit,
    reading_log_likelihood_ratio,
    smoothing_kernel,
)
from auvplume.probmap.quality import ALL_BITS, QualityGate

__all__ = [
    "ALL_BITS",
    "PHASES",
    "SEARCH",
    "SURVEY",
    "Background",
    "FluorescenceMap",
    "MapConfig",
    "MapResult",
    "QualityGate",
    "Reading",
    "estimate_background",
    "logistic",
    "logit",
    "reading_log_likelihood_ratio",
    "render",
    "save_csv",
    "save_png",
    "smoothing_kernel",
]
