"""pProbMapper's core: where the seep is, from PAH fluorescence readings and sonar targets.

``source`` is the estimate (a posterior over the source position from the plume forward model
of ``plume``); ``model`` stores the readings and keeps the per-cell map of the first version,
the baseline of ``benchmarks/localisation.py``; ``fallback`` and ``refine`` place the surveys
the PAH asks for (without a sonar target, and closer before the sample).
"""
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
from auvplume.probmap.plume import PlumeShape, plume_shape
from auvplume.probmap.quality import ALL_BITS, QualityGate
from auvplume.probmap.source import (
    NO_SONAR,
    SonarPrior,
    SonarTarget,
    SourceConfig,
    SourceEstimate,
    SourceMap,
    decluster,
    locate_source,
)

__all__ = [
    "ALL_BITS",
    "NO_SONAR",
    "PHASES",
    "SEARCH",
    "SURVEY",
    "Background",
    "FluorescenceMap",
    "MapConfig",
    "MapResult",
    "PlumeShape",
    "QualityGate",
    "Reading",
    "SonarPrior",
    "SonarTarget",
    "SourceConfig",
    "SourceEstimate",
    "SourceMap",
    "decluster",
    "estimate_background",
    "locate_source",
    "logistic",
    "logit",
    "plume_shape",
    "reading_log_likelihood_ratio",
    "render",
    "save_csv",
    "save_png",
    "smoothing_kernel",
]
