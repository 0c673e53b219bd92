"""benchmarks/localisation.py's P(seep) at the benchmark's own priors: the estimator's Bayes factor
moved from the user's prior to the benchmark's share of seeps, per prior the estimator used."""
from __future__ import annotations

import math
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from localisation import Outcome, at_own_priors, brier, reliability, unread_shares  # noqa: E402


def _logit(p):
    return math.log(p / (1 - p))


def test_the_benchmarks_priors_move_p_by_its_share_of_seeps_at_each_prior():
    seep, none = SimpleNamespace(seep=(0.0, 0.0)), SimpleNamespace(seep=None)
    # at the user's 1 %: 4 of 5 missions with a seep; at the target's 90 %: 1 of 2
    scenarios = [seep, seep, seep, seep, none, seep, none]
    outcomes = [Outcome(None, probability=p, prior=0.01) for p in (0.003, 0.003, 0.5, 1.0, 0.003)]
    outcomes += [Outcome(None, probability=p, prior=0.9) for p in (0.35, 0.35)]
    own, shares = at_own_priors(scenarios, outcomes)
    assert shares == {0.01: pytest.approx(0.8), 0.9: pytest.approx(0.5)}
    expected = 1 / (1 + math.exp(-(_logit(0.003) - _logit(0.01) + _logit(0.8))))
    assert own[0] == pytest.approx(expected) and own[4] == pytest.approx(expected)
    assert own[2] == pytest.approx(1 / (1 + math.exp(-(_logit(0.5) - _logit(0.01) + _logit(0.8)))))
    assert own[3] == pytest.approx(1.0)
    assert own[5] == pytest.approx(1 / (1 + math.exp(-(_logit(0.35) - _logit(0.9)))))
    # the Brier score and the table read the probabilities given
    truth = np.array([1, 1, 1, 1, 0, 1, 0])
    assert brier(scenarios, own) == pytest.approx(np.mean((own - truth) ** 2))
    assert any("seep in  50.0 %" in line for line in reliability(scenarios, own))


def test_where_the_estimators_prior_is_the_benchmarks_share_p_stays():
    scenarios = [SimpleNamespace(seep=(0.0, 0.0))] + [SimpleNamespace(seep=None)] * 3
    outcomes = [Outcome(None, probability=p, prior=0.25) for p in (0.9, 0.2, 0.1, 0.05)]
    own, _ = at_own_priors(scenarios, outcomes)
    assert own == pytest.approx([0.9, 0.2, 0.1, 0.05])
    # no estimate (too few readings): P 0, as in the table at the estimator's priors
    own, shares = at_own_priors(scenarios[:1] + scenarios[:1], [Outcome(None), outcomes[0]])
    assert own[0] == 0.0 and shares == {0.25: 1.0}


def test_the_unread_share_counts_the_seeps_whose_plume_alone_left_p_below_a_tenth():
    seep, none = SimpleNamespace(seep=(0.0, 0.0)), SimpleNamespace(seep=None)
    scenarios = [seep, seep, seep, none, seep, seep]
    outcomes = [Outcome(None, plume_probability=p, prior=0.01) for p in (0.002, 0.5, 0.09, 0.001)]
    outcomes += [Outcome(None, plume_probability=p, prior=0.9) for p in (0.02, 0.99)]
    # a field without a seep is not counted; the target's missions apart
    assert unread_shares(scenarios, outcomes) == {0.01: pytest.approx(2 / 3), 0.9: pytest.approx(0.5)}
