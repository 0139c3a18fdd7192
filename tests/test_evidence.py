"""The report's evidence on constructed inputs with known answers: metrics, claims, tables."""

from types import SimpleNamespace

import numpy as np
import pytest

from servoid.experiments.accuracy import accuracy_tables
from servoid.experiments.emps import EMPSStudy, emps_tables
from servoid.experiments.metrics import final_error_percent, rms_error, time_to_band
from servoid.experiments.paper import judge_claims
from servoid.experiments.runner import JobResult, MethodResult

# -- metrics -----------------------------------------------------------------------------


def test_rms_error_is_60_per_parameter():
    truth = [2.0, -1.0]
    hist = np.array([[1.0, -1.0], [3.0, -1.5], [2.0, -0.5], [2.0, -1.0]])
    # a: errors 1, -1, 0, 0 -> sqrt(2/4); b: 0, 0.5, -0.5, 0 -> sqrt(0.5/4)
    np.testing.assert_allclose(rms_error(hist, truth), [np.sqrt(0.5), np.sqrt(0.125)], rtol=1e-15)


def test_time_to_band_is_the_last_entry_into_the_band():
    t = np.arange(6) * 0.5
    truth = [10.0, 10.0, 10.0, -4.0]
    hist = np.array([
        # in band from the start / leaves and re-enters / ends outside / negative truth, enters at k=2
        [10.1, 10.1, 10.0, -5.0],
        [10.1, 11.0, 10.0, -4.5],
        [10.1, 10.1, 10.0, -4.05],
        [10.1, 9.0, 10.0, -3.95],
        [10.1, 10.1, 10.0, -4.0],
        [10.1, 10.1, 12.0, -4.0],
    ])
    out = time_to_band(t, hist, truth, band=0.02)
    assert out[0] == 0.0
    assert out[1] == 2.0          # last sample outside is k = 3 (9.0), so from k = 4 on
    assert np.isnan(out[2])       # outside at the end
    assert out[3] == 1.0          # |-4.05 + 4| = 0.05 <= 0.08 from k = 2 (t = 1.0)


def test_time_to_band_boundary_counts_as_inside():
    t = np.array([0.0, 1.0, 2.0])
    out = time_to_band(t, np.array([[0.0], [5.0], [3.0]]), [4.0], band=0.25)   # |error| = 1 = 0.25 * 4 exactly
    assert out[0] == 1.0


def test_final_error_percent():
    np.testing.assert_allclose(final_error_percent([1.1, -2.2], [1.0, -2.0]), [10.0, 10.0])


# -- claims --------------------------------------------------------------------------------

PARAMS = ("a", "b")


def _mr(method, err, rms=(1.0, 1.0), band=(5.0, 5.0)):
    return MethodResult(method, method, np.zeros(2), np.array(err, float), np.array(rms, float),
                        np.array(band, float), np.zeros(1), np.zeros((1, 2)), [])


def _job(methods):
    return JobResult("x", PARAMS, np.ones(2), {m.method: m for m in methods})


def _s6(prop_err=(0.5, -0.2), prop_rms=(0.1, 0.1), prop_band=(1.0, 1.0), ls_err=(0.1, 0.1)):
    return _job([_mr("batch-ls", ls_err), _mr("rls", (1.0, 1.0), (0.5, 0.5), (2.0, 2.0)),
                 _mr("rmc", (1.0, 1.0), (0.6, 0.6), (3.0, np.nan)), _mr("proposed", prop_err, prop_rms, prop_band)])


def _ideal(err):
    return _job([_mr("proposed", err)])


def _t1(errs):
    return [_job([_mr("proposed", (e, 0.0))]) for e in errs]


GOOD_T1 = _t1([500.0, 50.0, 2.0, 2.5, 2.4])


def test_faster_needs_lower_rms_and_earlier_band_for_every_parameter():
    assert judge_claims(_s6(), _ideal((0.5, 0.0)), GOOD_T1)["faster"][0] == "yes"
    # b: RMS worse than RLS -> partly (3 of 4 wins)
    v, ev = judge_claims(_s6(prop_rms=(0.1, 0.55)), _ideal((0.5, 0.0)), GOOD_T1)["faster"]
    assert v == "partly" and "lowest RMS error (60) for 1/2" in ev and "first into the 2 % band for 2/2" in ev
    # never in the band (NaN = outside at the end) and worse RMS: no
    v, ev = judge_claims(_s6(prop_rms=(9.0, 9.0), prop_band=(np.nan, np.nan)), _ideal((0.5, 0.0)), GOOD_T1)["faster"]
    assert v == "no"
    # said in words, as Table 3's '-': the report read "2 % band at inf s"
    assert "inf" not in ev and "in the 2 % band from never vs RLS (interpretation)" in ev and " s" in ev
    # a band time equal to RLS's is not faster
    v, ev = judge_claims(_s6(prop_band=(2.0, 1.0)), _ideal((0.5, 0.0)), GOOD_T1)["faster"]
    assert v == "partly" and "first into the 2 % band for 1/2" in ev


def test_the_claims_evidence_rounds_a_small_error_as_the_tables_do():
    # an off-line LS 0.0014 % off read "0.00 % (off-line LS)" beside Table 2's 0.001393: as if exact; the evidence now
    # rounds as the tables do (servoid.tables.fmt, four significant digits)
    ev = judge_claims(_s6(prop_err=(0.5468, 0.0), ls_err=(0.001393, 0.0)), _ideal((0.64, 0)), GOOD_T1)["offline"][1]
    assert "largest final error 0.5468 % (proposed) vs 0.001393 % (off-line LS)" in ev, ev


def test_offline_claim_is_within_one_point_of_the_batch_ls():
    assert judge_claims(_s6(prop_err=(1.1, 0.0), ls_err=(0.1, 0.0)), _ideal((0, 0)), GOOD_T1)["offline"][0] == "yes"
    assert judge_claims(_s6(prop_err=(1.2, 0.0), ls_err=(0.1, 0.0)), _ideal((0, 0)), GOOD_T1)["offline"][0] == "no"
    assert judge_claims(_s6(prop_err=(-1.2, 0.0), ls_err=(0.1, 0.0)), _ideal((0, 0)), GOOD_T1)["offline"][0] == "no"


@pytest.mark.parametrize("encoder, ideal, verdict", [
    ((2.5, 0.0), (2.0, 0.0), "yes"),      # quantization costs 0.5 point, converged: robust
    ((2.5, 0.0), (0.2, 0.0), "no"),       # below 3 % with the encoder, but the encoder costs 2.3 points
    ((0.6, 0.0), (0.65, 0.0), "yes"),     # the encoder run is even a little better
    ((304.4, 0.0), (304.0, 0.0), "partly"),  # quantization costs nothing, yet the method is off anyway
    ((40.0, 0.0), (4.0, 0.0), "no"),
])
def test_quantization_claim_is_the_encoder_run_against_the_ideal_sensor_run(encoder, ideal, verdict):
    v, ev = judge_claims(_s6(prop_err=encoder), _ideal(ideal), GOOD_T1)["quantization"]
    assert v == verdict, ev
    assert f"{encoder[0]:.4g} % with the 2000-pulse encoder vs {ideal[0]:.4g} % with an ideal sensor" in ev
    assert f"costs {encoder[0] - ideal[0]:+.2f} points" in ev


@pytest.mark.parametrize("errs, verdict", [
    ([500.0, 50.0, 2.0, 9.0, 2.4], "yes"),    # two sines suffice, four add nothing
    ([500.0, 50.0, 9.0, 2.9, 2.0], "yes"),    # three sines suffice; four better by 0.9 point only
    ([500.0, 50.0, 2.9, 9.0, 0.5], "partly"),  # two suffice, but four are better by 2.4 points
    ([500.0, 50.0, 4.0, 3.0, 0.5], "no"),     # neither x_d2 nor x_d3 within 3 %
])
def test_sines_claim_uses_x_d2_x_d3_and_x_d4(errs, verdict):
    v, ev = judge_claims(_s6(), _ideal((0.5, 0.0)), _t1(errs))["sines"]
    assert v == verdict, ev
    assert ev.startswith("largest final error per reference: x_d0 500 %, x_d1 50 %")


# -- tables --------------------------------------------------------------------------------

def test_accuracy_table_means_medians_and_seeds_in_band():
    nan = np.nan
    rows = [
        # ppr, method, differentiator, final %, RMS %, t2% (s)
        (0, "M", "D", np.array([1.0, -2.0]), np.array([10.0, 20.0]), np.array([1.0, nan])),
        (0, "M", "D", np.array([-3.0, 4.0]), np.array([30.0, 40.0]), np.array([3.0, nan])),
        (0, "M", "D", np.array([2.0, 0.0]), np.array([20.0, 60.0]), np.array([8.0, 5.0])),
        (500, "M", "D", np.array([1.0, 1.0]), np.array([1.0, 1.0]), np.array([nan, nan])),
    ]
    (t,) = accuracy_tables(rows, parameters=("a", "b"))
    assert t.columns == ["encoder ppr", "method", "differentiator", "seeds", "|err| a", "|err| b", "worst |err|",
                         "RMS a", "RMS b", "t2% a", "t2% b", "seeds in 2 % band (a/b)"]
    first, second = t.rows
    assert first[:4] == ["ideal", "M", "D", 3]
    np.testing.assert_allclose(first[4:11], [2.0, 2.0, 4.0, 20.0, 40.0, 3.0, 5.0])
    assert first[11] == "3/1 of 3"
    assert second[0] == 500 and np.isnan(second[9]) and np.isnan(second[10]) and second[11] == "0/0 of 1"
    assert "| 3/1 of 3 |" in t.to_markdown() and "| - |" in t.to_markdown()


def test_emps_tables_deviation_and_band_times():
    names = ["M", "Fv"]
    ref = {"M": 100.0, "Fv": 200.0}
    t = np.arange(4) * 1.0
    # M reaches 1 % at t = 2, Fv (within 2 % only) at t = 1 for 2 %, never for 1 %
    phys = np.array([[50.0, 100.0], [90.0, 203.0], [100.5, 203.0], [101.0, 203.0]])
    res = SimpleNamespace(label="Proposed", physical={"M": 101.0, "Fv": 203.0})
    val = {"batch-ls": SimpleNamespace(errors_percent={"position": 0.1, "velocity": 0.2, "acceleration": 3.0,
                                                       "force": 4.0})}
    study = EMPSStudy(names, ref, {"proposed": res, "batch-ls": SimpleNamespace(label="LS (off-line batch)")},
                      {"proposed": (t, phys)}, val)
    ident, valid = emps_tables(study)
    # the band times of every parameter, headed by their names (it read "M / Fv / Fc" whatever the names, and
    # left the fourth, the offset, out)
    assert ident.columns == ["method", "M", "Fv", "dev M %", "dev Fv %", "t1% M / Fv (s)", "t2% M / Fv (s)"]
    assert ident.rows[0] == ["IDIM-LS (reference)", 100.0, 200.0, 0.0, 0.0, "", ""]
    row = ident.rows[1]
    assert row[0] == "Proposed"
    np.testing.assert_allclose(row[1:5], [101.0, 203.0, 1.0, 1.5])
    assert row[5] == "2.00 / -" and row[6] == "2.00 / 1.00"
    assert valid.rows[0][0] == "IDIM-LS, published (benchmark)"
    assert valid.rows[1] == ["LS (off-line batch)", 0.1, 0.2, 3.0, 4.0]
