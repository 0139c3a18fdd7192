"""``servoid bench``: the peers' ratios printed beside each figure."""

from servoid.experiments.bench import peer_ratios


def test_peer_ratios_name_each_peer_or_say_absent():
    assert peer_ratios(100.0, {"numpy RLS": 4000.0, "padasip": 5400.0, "filterpy": None}) == \
        "numpy RLS 40x, padasip 54x, filterpy absent"
