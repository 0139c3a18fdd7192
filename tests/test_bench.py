"""``servoid bench``: the peers' ratios printed beside each figure; the start-up probes (imports, compile cache)."""

import pytest
from conftest import JIT_DISABLED

import servoid
from servoid.experiments.bench import peer_ratios


def test_peer_ratios_name_each_peer_or_say_absent():
    assert peer_ratios(100.0, {"numpy RLS": 4000.0, "padasip": 5400.0, "filterpy": None}) == \
        "numpy RLS 40x, padasip 54x, filterpy absent"


def test_import_time_reports_the_heavy_modules_an_import_loads():
    from servoid.experiments.bench import _import_time

    seconds, heavy = _import_time("servoid", repeat=1)
    assert seconds > 0 and heavy == []
    # the same probe names them when they are loaded
    assert _import_time("scipy.signal", repeat=1)[1] == ["scipy", "scipy.signal"]


@pytest.mark.skipif(JIT_DISABLED, reason="without the JIT nothing is compiled or cached")
def test_a_second_process_compiles_no_kernel(tmp_path):
    # numba's on-disk cache (cache=True on every kernel): the first identify in a fresh cache compiles,
    # the next process loads every kernel it needs from the cache
    from servoid.experiments.bench import _first_identify

    path = str(servoid.example_path("servo-benchmark"))
    _, cold = _first_identify(path, str(tmp_path))
    _, warm = _first_identify(path, str(tmp_path))
    assert cold["compiled"] > 0 and cold["from_cache"] == 0
    assert warm["compiled"] == 0 and warm["from_cache"] > 0
