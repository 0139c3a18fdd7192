"""The README's bench table is built from one ``servoid bench`` result: every figure named with what it measured."""

from servoid.experiments.bench import SWEEP_TRIALS_FACTOR, bench_table


def test_the_bench_table_names_the_trials_behind_each_throughput():
    res = {"samples": 20001, "parameters": 4, "trials": 40, "machine": {"cores": 2},
           "update_ns": {"exact hold step (RLS / proposed update)": 99.0},
           "closed_loop_ns": {"Python pipeline, a new record (simulate, then identify with its assessment)": 4e4},
           "monte_carlo_samples_per_s": {1: 9e5, 2: 1.3e6, "per_method": {"rls": 2.2e6, "proposed-corrected": 7e5}},
           "peak_rss_mib": {10: 250.0, 40: 250.0},
           "startup_s": {"cold": 16.0, "warm": 0.8}}
    rows = dict((name, value) for name, value in bench_table(res).rows)
    assert rows["Monte Carlo on 2 core(s), 40 trials, samples per second"] == 1.3e6
    many = SWEEP_TRIALS_FACTOR * 40
    assert rows[f"sweep on 2 core(s), {many} trials, rls, samples per second"] == 2.2e6
    assert rows[f"sweep on 2 core(s), {many} trials, proposed-corrected, samples per second"] == 7e5
    assert not any("per_method" in name for name in rows)
