"""The one-partition order statistics equal numpy's percentile, min, max and median exactly."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from ordirl_batch.quantiles import column_stats, median

finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)


@settings(max_examples=200, deadline=None)
@given(hnp.arrays(np.float64, st.tuples(st.integers(2, 300), st.integers(1, 8)), elements=finite))
def test_column_stats_are_numpys(Y):
    lo, hi, P = column_stats(Y)
    assert lo.tobytes() == Y.min(axis=0).tobytes()
    assert hi.tobytes() == Y.max(axis=0).tobytes()
    assert P.tobytes() == np.percentile(Y, [1.0, 99.0], axis=0).tobytes()


def test_column_stats_other_quantiles_and_ties():
    rng = np.random.default_rng(3)
    Y = np.round(rng.normal(size=(1251, 7)), 1)  # many ties
    for q in [(0.0, 100.0), (25.0, 75.0), (1.0, 99.0), (50.0, 99.9)]:
        _, _, P = column_stats(Y, q)
        assert P.tobytes() == np.percentile(Y, list(q), axis=0).tobytes()


@settings(max_examples=200, deadline=None)
@given(st.one_of(hnp.arrays(np.float64, st.integers(1, 400), elements=finite),
                 hnp.arrays(np.int64, st.integers(1, 400),
                            elements=st.integers(-2**62, 2**62))))
def test_median_is_numpys(a):
    assert median(a) == float(np.median(a))
