"""Resumable identification: a checkpoint mid-record resumes bit-identically."""

import numpy as np
import pytest
from conftest import config_from, short_example

import servoid
from servoid.checkpoint import load_checkpoint, save_checkpoint
from servoid.cli import main
from servoid.identification import OnlineIdentifier, identify_streaming
from servoid.io.log import Log


@pytest.mark.parametrize("method, source", [("proposed", None), ("rls", None), ("normalized-gradient", None),
                                            ("matched", None), ("proposed", "jacobi"), ("rls", "jacobi")])
def test_resume_from_a_checkpoint_is_bit_identical(tmp_path, method, source):
    # (a Jacobi source holds read-only weights, which are configuration: resuming once failed writing into them)
    extra = {} if source is None else {"identifier": {"differentiator": {"kind": source, "window": 0.05}}}
    cfg = config_from("servo-benchmark", simulation={"duration": 3.0}, **extra)
    log = servoid.simulate(cfg)
    whole = OnlineIdentifier(cfg, log.sample_time, method)
    for k in range(len(log)):
        whole.update(log.position[k], log.input[k], log.reference[k], log.reference_velocity[k])
    first = OnlineIdentifier(cfg, log.sample_time, method)
    half = len(log) // 2 + 17
    for k in range(half):
        first.update(log.position[k], log.input[k], log.reference[k], log.reference_velocity[k])
    save_checkpoint(tmp_path / "ck.npz", first, sample=half, config=cfg, method=method)
    second = OnlineIdentifier(cfg, log.sample_time, method)
    start = load_checkpoint(tmp_path / "ck.npz", second, config=cfg, method=method)
    assert start == half
    for k in range(start, len(log)):
        second.update(log.position[k], log.input[k], log.reference[k], log.reference_velocity[k])
    np.testing.assert_array_equal(second.theta, whole.theta)
    if whole.estimator.info is not None:
        np.testing.assert_array_equal(second.estimator.info.X, whole.estimator.info.X)


def test_streaming_identify_equals_identify_and_resumes(tmp_path):
    cfg = config_from("servo-benchmark", simulation={"duration": 2.0})
    log = servoid.simulate(cfg)
    batch = servoid.identify(log, cfg)
    ck = tmp_path / "ck.npz"
    res = identify_streaming(log, cfg, checkpoint=ck, checkpoint_every=500)
    np.testing.assert_array_equal(res.theta, batch.theta)
    # an interrupted run: the first 1000 samples only, checkpointed, then resumed on the whole record
    first = Log(**{k: v[:1000] for k, v in log.columns.items()})
    identify_streaming(first, cfg, checkpoint=ck)
    resumed = identify_streaming(log, cfg, resume=ck)
    np.testing.assert_array_equal(resumed.theta, batch.theta)
    assert resumed.settings["resumed_at"] == 1000
    assert resumed.settings["gains"] == batch.settings["gains"]
    # the assessment sees the resumed samples only, and says so; a checkpoint at the log's end is refused
    assert any(w.startswith("resumed at sample 1000 of 2001") for w in resumed.warnings)
    assert not any(w.startswith("resumed at") for w in res.warnings)
    identify_streaming(log, cfg, checkpoint=ck)
    with pytest.raises(servoid.ServoidError, match="the end of this log: nothing is left"):
        identify_streaming(log, cfg, resume=ck)


def test_checkpoint_of_another_configuration_is_refused(tmp_path):
    cfg = config_from("servo-benchmark", simulation={"duration": 0.5})
    other = config_from("servo-benchmark", simulation={"duration": 0.5}, controller={"kp": 2.0})
    online = OnlineIdentifier(cfg, 1e-3)
    save_checkpoint(tmp_path / "ck.npz", online, sample=0, config=cfg, method="proposed")
    with pytest.raises(servoid.ServoidError, match="another configuration"):
        load_checkpoint(tmp_path / "ck.npz", OnlineIdentifier(other, 1e-3), config=other)
    (tmp_path / "bad.npz").write_bytes(b"not a checkpoint")
    with pytest.raises(servoid.ServoidError, match="not a servoid checkpoint"):
        load_checkpoint(tmp_path / "bad.npz", online)


def test_a_tolerance_changed_between_runs_resumes_as_the_uninterrupted_run_with_it(tmp_path):
    # [identifier] tolerance judges the finished estimates only: a resume with another one was refused as "another
    # configuration (the [identifier] section(s) differ)"
    cfg = config_from("servo-benchmark", simulation={"duration": 2.0})
    strict = config_from("servo-benchmark", simulation={"duration": 2.0}, identifier={"tolerance": 0.01})
    log = servoid.simulate(cfg)
    ck = tmp_path / "ck.npz"
    identify_streaming(Log(**{k: v[:1000] for k, v in log.columns.items()}), cfg, checkpoint=ck)
    resumed = identify_streaming(log, strict, resume=ck)
    whole = identify_streaming(log, strict)
    np.testing.assert_array_equal(resumed.theta, whole.theta)
    # (the assessment of a resumed run sees the resumed samples only) judged with the tolerance it was resumed with
    assert any("wider than the tolerance of 0.01 %" in w for w in resumed.warnings), resumed.warnings
    # what the state depends on still refuses it, and a checkpoint that recorded the tolerance (before it was left
    # out) still resumes
    with pytest.raises(servoid.ServoidError, match=r"another configuration \(the \[identifier\] section"):
        identify_streaming(log, config_from("servo-benchmark", simulation={"duration": 2.0},
                                            identifier={"tolerance": 0.01, "theta0": [1.0, 1.0, 1.0, 1.0]}),
                           resume=ck)
    import servoid.checkpoint as checkpoint

    online = OnlineIdentifier(strict, 1e-3)
    save_checkpoint(tmp_path / "old.npz", online, sample=0, config=strict, method="proposed")
    with np.load(tmp_path / "old.npz") as z:
        arrays = {k: z[k] for k in z.files}
    import json

    meta = json.loads(str(arrays["__meta__"]))
    meta["config"] = checkpoint._hash(strict.raw)          # as a checkpoint before 2026-12-25 recorded it
    arrays["__meta__"] = np.array(json.dumps(meta))
    np.savez(tmp_path / "old.npz", **arrays)
    assert load_checkpoint(tmp_path / "old.npz", OnlineIdentifier(strict, 1e-3), config=strict) == 0


def test_cli_checkpoint_and_resume(tmp_path, capsys):
    cfg = short_example(tmp_path, "duffing", 4.0)
    log = tmp_path / "log.csv"
    assert main(["simulate", cfg, "-o", str(log)]) == 0
    ck = tmp_path / "ck.npz"
    assert main(["identify", str(log), "-c", cfg, "--checkpoint", str(ck), "--checkpoint-every", "1000",
                 "--json", str(tmp_path / "a.json")]) == 0
    assert ck.exists() and not list(tmp_path.glob(".*.tmp"))
    assert main(["identify", str(log), "-c", cfg, "--json", str(tmp_path / "b.json")]) == 0
    import json

    a = json.loads((tmp_path / "a.json").read_text())["parameters"]
    b = json.loads((tmp_path / "b.json").read_text())["parameters"]
    assert a == b
    # a count that cannot be one, and a count without a file to write, are refused before any work
    for every in ("0.5", "-5"):
        with pytest.raises(SystemExit):
            main(["identify", str(log), "-c", cfg, "--checkpoint", str(ck), "--force", "--checkpoint-every", every])
        assert "--checkpoint-every" in capsys.readouterr().err
    assert main(["identify", str(log), "-c", cfg, "--checkpoint-every", "100"]) == 2
    assert "give the file to write with --checkpoint" in capsys.readouterr().err


def test_fault_guard_state_survives_a_checkpoint(tmp_path):
    """Counts, events and the frozen-encoder snapshot are part of the checkpoint."""
    raw_cfg = config_from("servo-benchmark", simulation={"duration": 6.0},
                          faults={"frozen_time": 0.05, "frozen_motion": 0.05})
    log = servoid.simulate(raw_cfg)
    x = log.position.copy()
    x[2900:3300] = x[2900]                                    # frozen across the checkpoint at 3000
    cols = dict(log.columns, position=x)
    frozen = Log(**cols)
    whole = identify_streaming(frozen, raw_cfg)
    ck = tmp_path / "ck.npz"
    identify_streaming(Log(**{k: v[:3000] for k, v in cols.items()}), raw_cfg, checkpoint=ck)
    resumed = identify_streaming(frozen, raw_cfg, resume=ck)
    np.testing.assert_array_equal(resumed.theta, whole.theta)
    assert resumed.settings["faults"] == whole.settings["faults"]
    assert resumed.settings["fault_events"] == whole.settings["fault_events"]


@pytest.mark.parametrize("method", ["proposed", "matched", "proposed-filtered"])
def test_checkpoint_of_the_old_attribute_names_still_resumes(tmp_path, method):
    # checkpoints written before the kernel state was named store ws, cmem, dbuf and _pcfg
    import json

    from servoid.checkpoint import RENAMED_ATTRIBUTES

    cfg = config_from("servo-benchmark", simulation={"duration": 2.0})
    log = servoid.simulate(cfg)
    whole = OnlineIdentifier(cfg, log.sample_time, method)
    for k in range(len(log)):
        whole.update(log.position[k], log.input[k], log.reference[k], log.reference_velocity[k])
    first = OnlineIdentifier(cfg, log.sample_time, method)
    half = len(log) // 2 + 5
    for k in range(half):
        first.update(log.position[k], log.input[k], log.reference[k], log.reference_velocity[k])
    save_checkpoint(tmp_path / "new.npz", first, sample=half, config=cfg, method=method)
    back = {new: old for old, new in RENAMED_ATTRIBUTES.items()}
    with np.load(tmp_path / "new.npz") as z:
        saved = {k: z[k] for k in z.files}
    old = {}
    for key, value in saved.items():
        head, _, last = key.rpartition(".")
        old[f"{head}.{back[last]}" if last in back and key.startswith("s:") else key] = value
    renamed = [k for k in old if k.rpartition(".")[2] in RENAMED_ATTRIBUTES]
    assert renamed, "the estimator has no renamed attribute"
    np.savez(tmp_path / "old.npz", **old)
    json.loads(str(old["__meta__"]))
    second = OnlineIdentifier(cfg, log.sample_time, method)
    start = load_checkpoint(tmp_path / "old.npz", second, config=cfg, method=method)
    for k in range(start, len(log)):
        second.update(log.position[k], log.input[k], log.reference[k], log.reference_velocity[k])
    np.testing.assert_array_equal(second.theta, whole.theta)


@pytest.mark.parametrize("method", ["proposed", "rls"])
@pytest.mark.parametrize("old_name", ["L", "factor"])
def test_checkpoint_from_before_the_kept_factorisation_resumes(tmp_path, method, old_name):
    """Older checkpoints hold the scratch ``info.L`` (before the factor was kept) or the Cholesky factor
    ``info.factor`` (before ``X = L D L^T``), and no ``info.ldl``: the factorisation is rebuilt from X."""
    cfg = config_from("servo-benchmark", simulation={"duration": 2.0})
    log = servoid.simulate(cfg)
    whole = OnlineIdentifier(cfg, log.sample_time, method)
    for k in range(len(log)):
        whole.update(log.position[k], log.input[k], log.reference[k], log.reference_velocity[k])
    first = OnlineIdentifier(cfg, log.sample_time, method)
    half = len(log) // 2 + 5
    for k in range(half):
        first.update(log.position[k], log.input[k], log.reference[k], log.reference_velocity[k])
    save_checkpoint(tmp_path / "new.npz", first, sample=half, config=cfg, method=method)
    with np.load(tmp_path / "new.npz") as z:
        saved = {k: z[k] for k in z.files}
    keys = [k for k in saved if k.endswith(".info.ldl")]
    assert keys
    old = {k: v for k, v in saved.items() if k not in keys}
    for k in keys:
        # what the old kernel left there: stale scratch, or a Cholesky factor that is not L D L^T
        old[k[:-len("ldl")] + old_name] = np.full_like(saved[k], 7.0)
    np.savez(tmp_path / "old.npz", **old)
    second = OnlineIdentifier(cfg, log.sample_time, method)
    start = load_checkpoint(tmp_path / "old.npz", second, config=cfg, method=method)
    for k in range(start, len(log)):
        second.update(log.position[k], log.input[k], log.reference[k], log.reference_velocity[k])
    np.testing.assert_allclose(second.theta, whole.theta, rtol=1e-9)


def _corrected_checkpoint(tmp_path, seconds, *, identifier=None, after=5):
    """A zoo plant's record through the default proposed (proposed-corrected): the uninterrupted run and the
    entries of a checkpoint written ``after`` samples past the middle; returns ``(cfg, log, whole, saved)``."""
    import copy

    from servoid.experiments.zoo import draw_plants
    from servoid.io.config import parse_config

    raw = copy.deepcopy(draw_plants(2, 1, duration=(seconds, seconds))[1].raw)
    raw["identifier"].update(identifier or {})
    cfg = parse_config(raw)
    log = servoid.simulate(cfg)
    whole = OnlineIdentifier(cfg, log.sample_time, "proposed")
    for k in range(len(log)):
        whole.update(log.position[k], log.input[k], log.reference[k], log.reference_velocity[k])
    first = OnlineIdentifier(cfg, log.sample_time, "proposed")
    half = len(log) // 2 + after
    for k in range(half):
        first.update(log.position[k], log.input[k], log.reference[k], log.reference_velocity[k])
    save_checkpoint(tmp_path / "new.npz", first, sample=half, config=cfg, method="proposed")
    with np.load(tmp_path / "new.npz") as z:
        return cfg, log, whole, {k: z[k] for k in z.files}


def _resume(tmp_path, old: dict, cfg, log):
    """Resume the default proposed from the checkpoint entries ``old`` to the record's end; returns the identifier."""
    np.savez(tmp_path / "old.npz", **old)
    second = OnlineIdentifier(cfg, log.sample_time, "proposed")
    start = load_checkpoint(tmp_path / "old.npz", second, config=cfg, method="proposed")
    for k in range(start, len(log)):
        second.update(log.position[k], log.input[k], log.reference[k], log.reference_velocity[k])
    return second


def test_checkpoint_of_proposed_corrected_before_the_quantized_shadow_resumes(tmp_path):
    """Written before the shadow was measured like the plant: a 4-entry cstate, a 7-entry csettings; padded with
    zeros (no grid offset, no quantization) the run resumes exactly as an unquantized run."""
    cfg, log, whole, saved = _corrected_checkpoint(tmp_path, 3.0, identifier={"proposed-corrected": {"quantum": 0.0}})
    keys = {k: k.rpartition(".")[2] for k in saved if k.rpartition(".")[2] in ("cstate", "_csettings")}
    assert sorted(keys.values()) == ["_csettings", "cstate"]
    old = dict(saved)
    for k, last in keys.items():
        assert not np.any(saved[k][4:] if last == "cstate" else saved[k][7]), "unquantized: no offset, quantum 0"
        old[k] = saved[k][:4] if last == "cstate" else saved[k][:7]
    np.testing.assert_array_equal(_resume(tmp_path, old, cfg, log).theta, whole.theta)


@pytest.mark.parametrize("change", [False, True])
def test_checkpoint_of_proposed_corrected_with_two_rings_resumes_or_says_why(tmp_path, change):
    """Written when the plant and the shadow had a differentiator each (a ring of positions and a ring of the
    shadow's measured positions): the ring of their difference is rebuilt and the run resumes bit-identically;
    with the change detector's flattened replay buffer it cannot be, and the error says so."""
    from servoid.errors import ServoidError

    cfg, log, whole, old = _corrected_checkpoint(tmp_path, 2.0, identifier={"change": {"enabled": True}} if change
                                                 else None, after=3)
    ring = next(k for k in old if k.endswith(".diff_fir"))
    head = ring[: -len("diff_fir")]
    L = old[ring].size // 2
    single = old.pop(ring)[:L]
    assert L % 2 == 1 and np.any(single != 0.0)
    # the old layout: two single rings of 2 D + 1 slots, one shared pointer; their difference is the ring of
    # y - q_s (2 r - r = r exactly)
    old[head + "plant_fir"] = 2.0 * single
    old[head + "shadow_fir"] = single.copy()
    old[head + "plant_count"] = old[head + "diff_count"]
    old[head + "shadow_count"] = old.pop(head + "diff_count")
    if change:
        with pytest.raises(ServoidError, match="replay buffer"):
            _resume(tmp_path, old, cfg, log)
        return
    np.testing.assert_array_equal(_resume(tmp_path, old, cfg, log).theta, whole.theta)


def test_checkpoint_of_proposed_corrected_with_a_single_ring_resumes_bit_identically(tmp_path):
    """Written when the ring of y - q_s held each sample once (2 D + 1 slots, odd): the doubled ring is that ring
    twice, and the run resumes bit-identically."""
    cfg, log, whole, old = _corrected_checkpoint(tmp_path, 2.0, after=7)
    ring = next(k for k in old if k.endswith(".diff_fir"))
    L = old[ring].size // 2
    assert L % 2 == 1 and np.array_equal(old[ring][:L], old[ring][L:])
    old[ring] = old[ring][:L]
    np.testing.assert_array_equal(_resume(tmp_path, old, cfg, log).theta, whole.theta)


@pytest.mark.parametrize("started", [True, False])
def test_checkpoint_of_proposed_corrected_before_the_shadow_kept_its_position(tmp_path, started):
    """Written when the shadow's buffer held (w2, w2') alone: after the estimation system started the position
    column is never read again, and the run resumes bit-identically; before the start it cannot be completed."""
    from servoid.errors import ServoidError

    cfg, log, whole, saved = _corrected_checkpoint(tmp_path, 2.0, after=3)
    old = dict(saved)
    key = next(k for k in old if k.endswith(".sbuf"))
    assert old[key].shape[1] == 3
    old[key] = old[key][:, :2]
    if started:
        np.testing.assert_array_equal(_resume(tmp_path, old, cfg, log).theta, whole.theta)
        return
    cs = next(k for k in old if k.endswith(".cstate"))
    old[cs] = old[cs].copy()
    old[cs][1] = 0.0                                      # CS_STARTED: as if written before the start
    # without a user's initial state the start reads the plant's own position: the column is not needed
    np.savez(tmp_path / "old.npz", **old)
    load_checkpoint(tmp_path / "old.npz", OnlineIdentifier(cfg, log.sample_time, "proposed"), config=cfg,
                    method="proposed")
    cc = next(k for k in old if k.endswith("._csettings"))
    old[cc] = old[cc].copy()
    old[cc][4] = 1.0                                      # CC_HAS_INITIAL: the start would read the missing column
    with pytest.raises(ServoidError, match="before the estimation system started from a user's initial state"):
        _resume(tmp_path, old, cfg, log)


@pytest.mark.parametrize("case", ["development layout", "replay buffer"])
def test_a_proposed_corrected_checkpoint_that_cannot_be_migrated_says_why(tmp_path, case):
    import copy

    from servoid.errors import ServoidError
    from servoid.experiments.zoo import draw_plants
    from servoid.io.config import parse_config

    raw = copy.deepcopy(draw_plants(2, 1, duration=(1.0, 1.0))[1].raw)
    if case == "replay buffer":
        raw["identifier"]["change"] = {"enabled": True}
    cfg = parse_config(raw)
    log = servoid.simulate(cfg)
    est = OnlineIdentifier(cfg, log.sample_time, "proposed")
    for k in range(300):
        est.update(log.position[k], log.input[k], log.reference[k], log.reference_velocity[k])
    save_checkpoint(tmp_path / "new.npz", est, sample=300, config=cfg, method="proposed")
    with np.load(tmp_path / "new.npz") as z:
        old = {k: z[k] for k in z.files}
    key = next(k for k in old if k.endswith(".cstate"))
    if case == "replay buffer":
        assert any(k.endswith("replay.vectors") for k in old)
        old[key] = old[key][:4]
        match = "replay buffer"
    else:
        old[key] = old[key][:5]
        match = "development version"
    np.savez(tmp_path / "old.npz", **old)
    with pytest.raises(ServoidError, match=match):
        load_checkpoint(tmp_path / "old.npz", OnlineIdentifier(cfg, log.sample_time, "proposed"), config=cfg,
                        method="proposed")


def test_a_checkpoint_whose_filter_was_derived_otherwise_is_refused(tmp_path):
    """A checkpoint of the same configuration file written by a servoid that derived rls's state-variable filter
    differently (the fixed 20, 400 before it was placed by the reference) is refused, not resumed as a mix."""
    cfg = config_from("duffing", simulation={"duration": 1.0}, identifier={"uncertainty": "none"})
    old = config_from("duffing", simulation={"duration": 1.0}, identifier={"uncertainty": "none"},
                      **{"identifier.rls": {"r1": 20.0, "r2": 400.0}})
    log = servoid.simulate(cfg)
    first = OnlineIdentifier(old, log.sample_time, "rls")
    for k in range(300):
        first.update(log.position[k], log.input[k], log.reference[k], log.reference_velocity[k])
    # written as that version would have: this configuration's fingerprint, the old filter's state
    save_checkpoint(tmp_path / "ck.npz", first, sample=300, config=cfg, method="rls")
    with pytest.raises(servoid.ServoidError, match="stage.Ad.*r1 and r2"):
        load_checkpoint(tmp_path / "ck.npz", OnlineIdentifier(cfg, log.sample_time, "rls"), config=cfg, method="rls")


def test_a_proposed_filtered_checkpoint_of_other_derived_gains_is_refused(tmp_path):
    """A checkpoint of ``proposed-filtered`` written with other weights and filter (those derived before, named here)
    on a configuration that sets the same P0 is refused by name, not resumed with the old gains under the new
    report; the same configuration resumes."""
    from servoid.estimators.defaults import output_error_weights

    cfg = config_from("servo-benchmark", simulation={"duration": 1.0},
                      **{"identifier.proposed-filtered": {"P0": 1e4}})
    w = output_error_weights(cfg.plant.phi, cfg.theta0(), cfg.controller.kp, cfg.controller.kd, (9.0, 5.0))
    old = config_from("servo-benchmark", simulation={"duration": 1.0},
                      **{"identifier.proposed-filtered": {"P0": 1e4, "r1": 112.0, "r2": 6400.0, **w}})
    log = servoid.simulate(cfg)
    first = OnlineIdentifier(old, log.sample_time, "proposed-filtered")
    for k in range(300):
        first.update(log.position[k], log.input[k], log.reference[k], log.reference_velocity[k])
    save_checkpoint(tmp_path / "ck.npz", first, sample=300, config=cfg, method="proposed-filtered")
    with pytest.raises(servoid.ServoidError, match="Ad.*differ|_settings.*differ"):
        load_checkpoint(tmp_path / "ck.npz", OnlineIdentifier(cfg, log.sample_time, "proposed-filtered"),
                        config=cfg, method="proposed-filtered")
    assert load_checkpoint(tmp_path / "ck.npz", OnlineIdentifier(old, log.sample_time, "proposed-filtered"),
                           config=cfg, method="proposed-filtered") == 300


@pytest.mark.parametrize("method", ["proposed", "proposed-corrected"])
def test_a_checkpoint_of_the_proposed_method_with_other_derived_weights_is_refused(tmp_path, method):
    """Written while the defaults derived other weights (before the weights' damping floor: the rule's own mu2),
    it is refused by name instead of resuming with them under the new report; the same weights resume."""
    import copy

    from servoid.estimators.defaults import output_error_weights
    from servoid.io.config import parse_config

    raw = copy.deepcopy(config_from("servo-benchmark", simulation={"duration": 1.0}).raw)
    raw["identifier"].pop("proposed", None)                  # derived weights
    cfg = parse_config(raw)
    w = output_error_weights(cfg.plant.phi, cfg.theta0(), cfg.controller.kp, cfg.controller.kd, damping_floor=0.0)
    old_raw = copy.deepcopy(raw)
    old_raw["identifier"][method] = dict(w)
    old = parse_config(old_raw)
    log = servoid.simulate(cfg)
    first = OnlineIdentifier(old, log.sample_time, method)
    for k in range(300):
        first.update(log.position[k], log.input[k], log.reference[k], log.reference_velocity[k])
    save_checkpoint(tmp_path / "ck.npz", first, sample=300, config=cfg, method=method)
    with pytest.raises(servoid.ServoidError, match="_settings.*differ"):
        load_checkpoint(tmp_path / "ck.npz", OnlineIdentifier(cfg, log.sample_time, method), config=cfg, method=method)
    assert load_checkpoint(tmp_path / "ck.npz", OnlineIdentifier(old, log.sample_time, method), config=cfg,
                           method=method) == 300


@pytest.mark.parametrize("wrap", ["identifier", "fault guard"])
def test_a_kalman_checkpoint_of_another_derived_noise_variance_is_refused(tmp_path, wrap):
    """Written while kalman kept R = 1 beside its relative prior (before R was divided by the prior's unit scale), it
    is refused by name instead of resuming with the old R under the new report; the same R resumes.  Through the
    resume paths too: a fault guard (identify --resume) holds the estimator one level deeper."""
    from servoid.streaming import guarded_identifier

    make = OnlineIdentifier if wrap == "identifier" else guarded_identifier
    cfg = config_from("duffing", simulation={"duration": 1.0}, identifier={"uncertainty": "none"})
    old = config_from("duffing", simulation={"duration": 1.0}, identifier={"uncertainty": "none"},
                      **{"identifier.kalman": {"R": 1.0}})
    fresh = OnlineIdentifier(cfg, cfg.simulation.sample_time, "kalman")
    assert fresh.estimator.R != 1.0          # the derived R differs from the old one, or the test proves nothing
    log = servoid.simulate(cfg)
    first = make(old, log.sample_time, "kalman")
    for k in range(300):
        first.update(log.position[k], log.input[k], log.reference[k], log.reference_velocity[k])
    save_checkpoint(tmp_path / "ck.npz", first, sample=300, config=cfg, method="kalman")
    with pytest.raises(servoid.ServoidError, match=r"\bR\b.*differ.*kalman's R"):
        load_checkpoint(tmp_path / "ck.npz", make(cfg, log.sample_time, "kalman"), config=cfg, method="kalman")
    assert load_checkpoint(tmp_path / "ck.npz", make(old, log.sample_time, "kalman"), config=cfg,
                           method="kalman") == 300


def test_a_checkpoint_loaded_into_another_kind_of_identifier_is_refused(tmp_path):
    # restore_state skips the keys an object lacks: a guarded identifier's checkpoint loaded into a bare identifier
    # returned its sample count and restored nothing (the estimates stayed theta0)
    cfg = servoid.load_config(servoid.example_path("servo-benchmark"))
    ck = tmp_path / "ck.npz"
    made = {"guarded": lambda: servoid.guarded_identifier(cfg, 0.001, "rls"),
            "bare": lambda: OnlineIdentifier(cfg, 0.001, "rls")}
    for kind, make in made.items():
        ident = make()
        for k in range(1500):
            s = np.sin(0.003 * k)
            ident.update(s, 0.5 * s, s, 0.0)
        assert not np.array_equal(ident.theta, ident.online.estimator.theta0 if kind == "guarded" else
                                  ident.estimator.theta0)
        save_checkpoint(ck, ident, sample=1500, config=cfg)
        other = made["bare" if kind == "guarded" else "guarded"]()
        with pytest.raises(servoid.ServoidError, match=r"holds the state of a (guarded identifier|servoid.OnlineIdentifier)"
                                                       r".*nothing of it would be restored"):
            load_checkpoint(ck, other, config=cfg)
        same = make()
        assert load_checkpoint(ck, same, config=cfg) == 1500
        np.testing.assert_array_equal(same.theta, ident.theta)


@pytest.mark.parametrize("method", ["proposed", "rls"])
def test_a_checkpoint_loaded_into_an_identifier_of_another_sample_time_says_so(tmp_path, method):
    # before: "written with other settings of the estimator ... servoid 0.1.0 derived them differently", the same
    # servoid
    cfg = servoid.load_config(servoid.example_path("servo-benchmark"))
    ck = tmp_path / "ck.npz"
    save_checkpoint(ck, servoid.guarded_identifier(cfg, 0.001, method), sample=0, config=cfg)
    with pytest.raises(servoid.ServoidError, match=r"written by an identifier of sample time 0.001 s, and it is loaded "
                                                   r"into one of 0.002 s; build it with sample_time = 0.001"):
        load_checkpoint(ck, servoid.guarded_identifier(cfg, 0.002, method), config=cfg)
    assert load_checkpoint(ck, servoid.guarded_identifier(cfg, 0.001, method), config=cfg) == 0
