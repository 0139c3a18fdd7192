"""The servoid command line.

    servoid reproduce [--out DIR] [--quick] [--cores K] [--update-readme README.md] [--force] [--quiet]
    servoid demo [--example NAME] [--out DIR] [--force]
    servoid simulate CONFIG -o LOG.csv [--force]
    servoid identify LOG.csv -c CONFIG [--method M] [--json OUT.json] [--plot OUT.png] [--force]
    servoid identify --example emps [--method batch-ls]
    servoid validate LOG -c CONFIG --parameters RESULT.json [--json OUT.json] [--plot OUT.png] [--force]
    servoid bench [--trials N] [--cores K]
    servoid sweep CONFIG --trials N [--cores K | --dask ADDRESS | --dask local] [--out DIR]
    servoid tune LOG -c CONFIG [--budget N] [--twins N] [--method proposed|matched] [-o TUNED.toml] [--force]
    servoid zoo [--plants N] [--seed S] [--methods M,M] [--damping LO,HI] [--velocity-source V] [--reference named|recorded] [--cores K | --dask ADDRESS] [--out DIR]
    servoid load-change [--plants N] [--seed S] [--methods M,M] [--factor F] [--cores K] [--out DIR]
    servoid live -c CONFIG --listen udp://HOST:PORT|- [--http HOST:PORT] [--out DIR] [--samples N] [--resume]
    servoid replay LOG -c CONFIG --to udp://HOST:PORT [--speed X|max] [--drop P] [--duplicate P] [--reorder P]
    servoid examples

CONFIG may be a path or the name of a shipped example (servoid examples).
Errors in the input are reported as one line naming the field, the value and the fix,
with exit status 2; so is a command that had nothing to work on (``servoid live`` that received
no valid sample, after writing its result).  An interrupt exits with status 130, SIGTERM with 143, each having
ended its worker processes and left no output half-written (``servoid live`` ends its run cleanly on SIGINT and
SIGTERM instead).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import copy
import json
import re
import sys
import time
from pathlib import Path

from ._version import __version__
from .api import example_path, examples, identify, load_config, simulate
from .control.pd import VELOCITY_SOURCES
from .atomic import (atomic_paths, atomic_write_bytes, atomic_write_json, atomic_write_text,
                     check_distinct_outputs, check_output, check_output_dir, check_outputs_spare_inputs,
                     ensure_writable_dir)
from .errors import ServoidError, did_you_mean
from .estimators.registry import METHODS as REGISTRY, online_methods
from .export import to_json_dict
from .identification import identify_streaming
from .io.readers import read_log
from .live.replay import rate_warning, replay, summary as replay_summary
from .live.link import MAX_WINDOW_SECONDS
from .live.server import LiveServer, parse_udp
from .live.session import LiveSession, warm_up
from .parallel import check_cores, one_blas_thread
from .progress import Progress, StageLog, stages

#: ``servoid identify`` names its stages on stderr (``--quiet``: not) for a record of at least this many samples
#: (100 s at 1 kHz: about half a minute of work, most of it the assessment's).
PROGRESS_SAMPLES = 100_000
from .simulation.closed_loop import uncontrolled
from .validation import validate

__all__ = ["main"]


def _config(arg: str, option: str | None = None):
    """The configuration ``arg`` names: a file, or a shipped example's name.

    Parameters
    ----------
    arg : str
        A path, or the name of a shipped example (``servoid examples``).
    option : str, optional
        ``"--example"`` when the user gave a name with ``--example``: a name that is no example is
        then refused with the list of examples (so is a ``-c`` name that is neither a file nor an example).
    """
    p = Path(arg)
    if p.exists():
        return load_config(p)
    if not arg.endswith(".toml") and arg in examples():
        return load_config(example_path(arg))
    names = ", ".join(examples())
    if option == "--example":
        raise ServoidError(f"--example {arg!r} is not a shipped example{did_you_mean(arg, examples())}; choose one "
                           f"of: {names} (servoid examples lists them with their files)")
    if not arg.endswith(".toml") and p.name == arg:             # a bare name, not a path
        raise ServoidError(f"config {arg!r} is neither a file nor a shipped example{did_you_mean(arg, examples())}; "
                           f"give a config file's path or one of the examples: {names}")
    stem = p.name.removesuffix(".toml")
    if stem in examples():
        # before: `-c examples/emps.toml` (the docs' path, a checkout's) in a user's own directory said only "does
        # not exist", and `servo-benchmark.toml` was answered with the Python call load_config(example_path(...))
        raise ServoidError(f"config file {arg!r} does not exist (paths are read from the current directory, "
                           f"{str(Path.cwd())!r}); for the shipped example give its name, {stem!r}, in place of the "
                           f"path (servoid examples lists the examples and their files; copy one to edit it)")
    return load_config(p)


def _config_of(args):
    """The configuration of a command that takes ``-c CONFIG`` or ``--example NAME``."""
    return _config(args.config) if args.config else _config(args.example, "--example")


#: The program's description in ``servoid --help`` (plain text, no markup).
DESCRIPTION = ("servoid: on-line closed-loop parameter identification of second-order nonlinear systems "
               "(Miranda-Colorado 2018), with baselines, diagnostics and the paper's studies.")

#: ``--method`` choices: every registered method.
METHODS = tuple(REGISTRY)
#: ``--method`` choices with one line each, shown under the commands that take ``--method``.
METHODS_EPILOG = "methods:\n" + "\n".join(f"  {m.name:<21}{m.description}" for m in REGISTRY.values())
#: the methods ``servoid live`` runs (the on-line ones: ``servoid.assembly.build_estimator`` refuses the others)
LIVE_METHODS = online_methods()
LIVE_METHODS_EPILOG = "methods (on-line):\n" + "\n".join(f"  {n:<21}{REGISTRY[n].description}" for n in LIVE_METHODS)
#: the methods ``servoid zoo`` runs without ``--methods``: ``servoid.experiments.zoo.DEFAULT_METHODS`` (every method but
#: ``proposed-corrected``, what ``proposed`` runs as there), not imported here to keep the studies out of start-up;
#: tests/test_cli.py checks that the two agree
ZOO_DEFAULT_METHODS = tuple(m for m in METHODS if m != "proposed-corrected")
#: ``servoid zoo --reference`` choices: ``servoid.experiments.zoo.REFERENCE_MODES`` (tests/test_zoo.py checks them)
ZOO_REFERENCE_MODES = ("named", "recorded")


def _stderr(args):
    """Where progress goes: stderr, or nowhere with ``--quiet``."""
    return None if getattr(args, "quiet", False) else sys.stderr


def _check_new(path: str | None, force: bool, option: str | None = None) -> None:
    """Refuse an output before any work: an existing file without ``--force``, a directory or a device always; with
    ``option`` (how the message names it, e.g. ``"-o"``) also one in a folder that cannot be written (``servoid tune
    -o /proc/x/tuned.toml`` scored every candidate, then failed writing)."""
    if path:
        check_output(path, overwrite=force)
        if option:
            ensure_writable_dir(Path(path).parent, option=f"{option}'s folder")


def _samples_every(text: str) -> int:
    """``--checkpoint-every N``: a whole number of samples >= 0 (0: only at the end)."""
    try:
        n = int(text)
    except ValueError:
        n = -1
    if n < 0:
        raise argparse.ArgumentTypeError(f"{text!r}: give a whole number of samples >= 1 (or 0: only at the end)")
    return n


def _check_seed(seed: int) -> None:
    """``--seed``: a whole number >= 0 (numpy's generators refuse a negative one with a bare ValueError)."""
    if seed < 0:
        raise ServoidError(f"--seed {seed}: give a whole number >= 0")


def _check_out(path: str | None) -> None:
    """Refuse an ``--out`` folder that is a file, before any work."""
    if path:
        check_output_dir(path, option="--out")


def _cmd_simulate(args) -> int:
    cfg = _config(_config_given(args))
    _check_new(args.output, args.force, "-o")
    check_outputs_spare_inputs([("-o", args.output)], [("configuration", cfg.source)])
    log = simulate(cfg)
    log.to_csv(args.output)
    print(f"wrote {args.output}: {len(log)} samples, sample time {log.sample_time:g} s")
    for warning in (_saturation_warning(cfg, log), _sensor_step_warning(cfg, log)):
        if warning:
            print(warning)
    why = uncontrolled(cfg.plant, cfg.plant.theta_array())
    if why is not None:
        # a plant the loop cannot act on was simulated without a word (it is refused only where it diverges)
        print(f"warning: {why[0]} = {why[1]}: {why[2].split(', so ')[0]}: the log's input is the command the PD law "
              f"computed, which the plant never received, and the record is the plant's free motion, not a closed "
              f"loop; {why[2].rsplit('; ', 1)[1]}")
    return 0


#: The fraction of samples at the actuator limit above which ``servoid simulate`` warns.
SATURATED_FRACTION = 0.5


def _saturation_warning(cfg, log) -> str | None:
    """A warning when the simulated command sits at ``[controller] saturation`` on most samples, or None.

    A loop held at its limit does not follow the reference (a pendulum with ``saturation = 0.01``: 99.8 % of the
    samples at the limit, the position within -0.18..0 rad for a reference of +/-1.75 rad), and its record
    identifies little; ``simulate`` wrote it without a word.
    """
    sat = cfg.controller.saturation
    if sat is None or len(log) == 0:
        return None
    import numpy as np

    frac = float(np.mean(np.abs(log.input) >= sat * (1.0 - 1e-9)))
    if frac <= SATURATED_FRACTION:
        return None
    return (f"warning: the command is at controller.saturation = {sat:g} on {100 * frac:.3g} % of the samples: the "
            "loop is held at its limit and does not follow the reference as the PD law asks; raise the limit, "
            "lower the reference's amplitudes, or check the gains")


#: The fewest sensor steps across the motion asked for below which ``servoid simulate`` warns.
SENSOR_STEPS_ACROSS = 4


def _sensor_step_warning(cfg, log) -> str | None:
    """A warning when the sensor's step is coarse against the motion asked for (the reference's range and the
    initial error): fewer than :data:`SENSOR_STEPS_ACROSS` steps across it, or None.

    ``encoder_ppr = 1`` (or ``resolution = 1``, a count written for the step) on a +/-1 rad reference: the loop read
    three values, -2 pi, 0 and 2 pi, its PD law acted on that staircase, the position wandered over +/-3.2 rad, and
    ``simulate`` wrote it without a word (the loop-loss test allows ten sensor steps of error).
    """
    step = cfg.sensor.step
    if not step > 0 or len(log) == 0:
        return None
    import numpy as np

    x0 = log.true_position[0] if log.true_position is not None else cfg.plant.initial_state[0]
    scale = float(np.ptp(log.reference) + abs(x0 - log.reference[0]))
    if not scale > 0 or scale / step >= SENSOR_STEPS_ACROSS:
        return None
    given = f"encoder_ppr = {cfg.sensor.encoder_ppr}" if cfg.sensor.encoder_ppr else f"resolution = {step:g}"
    return (f"warning: the motion asked for ({scale:.4g}: the reference's range and the initial error) is "
            f"{scale / step:.2g} steps of the sensor's {step:.4g} (sensor.{given}): the PD law sees a staircase of a "
            "few counts, not the motion; give the encoder's counts per revolution after quadrature (encoder_ppr) or its "
            "step in position units (resolution)")


def _report(result, json_path=None, plot_path=None, config=None) -> None:
    print(result.table())
    outs = [p for p in (json_path, plot_path) if p]
    # both files or neither, as validate and demo write theirs: an interrupt while the figure was drawn left the JSON
    # without it (a review, 2026-12-24)
    with atomic_paths(outs) as tmps:
        tmp = dict(zip(outs, tmps))
        if json_path:
            atomic_write_json(tmp[json_path], to_json_dict(result, config) if config is not None else result.to_dict())
        if plot_path:
            _save_plot(result.plot(), tmp[plot_path], plot_path)
    for p in outs:
        print(f"wrote {p}")


def _log_path(args, cfg) -> str:
    if args.log:
        return args.log
    if cfg.log.path:
        return cfg.log.path
    raise ServoidError("no log given: name the log file (servoid identify LOG -c CONFIG) or set [log] path in the config")


def _check_plot(path: str | None) -> None:
    """Refuse a ``--plot`` file named for another format than PNG, PDF or SVG, before any work (``--plot result.pdf``
    wrote PNG bytes under that name, which a PDF viewer does not open; it is a PDF now)."""
    if path:
        from .plotting.figures import figure_format

        figure_format(path, option="--plot")


def _save_plot(fig, tmp, path) -> None:
    """Write ``fig`` to ``tmp``, the temporary file of the output ``path``, in the format ``path``'s suffix names."""
    from .plotting.figures import figure_format, save_figure

    save_figure(fig, tmp, format=figure_format(path, option="--plot"))


def _cmd_identify(args) -> int:
    started = time.perf_counter()
    cfg = _config_of(args)
    _check_plot(args.plot)
    for p, option in ((args.json, "--json"), (args.plot, "--plot")):
        _check_new(p, args.force, option)
    check_distinct_outputs((args.json, args.plot))
    # the checkpoint (and the one resumed from) is a file of its own: --checkpoint x --json x wrote the checkpoint, then
    # the JSON over it, without a word
    check_distinct_outputs((args.json, args.plot, args.checkpoint))
    check_distinct_outputs((args.json, args.plot, args.resume))
    if args.checkpoint_every and not args.checkpoint:
        raise ServoidError(f"--checkpoint-every {args.checkpoint_every}: give the file to write with --checkpoint "
                           "FILE.npz (without it nothing is written)")
    if args.checkpoint and args.checkpoint != args.resume:
        _check_new(args.checkpoint, args.force, "--checkpoint")
    log_path = _log_path(args, cfg)
    check_outputs_spare_inputs([("--json", args.json), ("--plot", args.plot), ("--checkpoint", args.checkpoint)],
                               [("log", log_path), ("configuration", cfg.source)])
    log = read_log(log_path, cfg.log)
    # a long record takes minutes (the assessment's twins, the comparison's batch LS): its stages on stderr, the
    # elapsed time from the command's start (reading 10^6 rows takes seconds, and was not counted), and the end
    reporter = StageLog(_stderr(args), "identify", t0=started) if len(log) >= PROGRESS_SAMPLES else None
    if reporter is not None:
        reporter.stage(f"read {log_path}, {len(log)} rows")
    if args.checkpoint or args.resume:
        result = identify_streaming(log, cfg, args.method, checkpoint=args.checkpoint,
                                    checkpoint_every=args.checkpoint_every, resume=args.resume)
        if args.checkpoint:
            print(f"checkpoint {args.checkpoint} at sample {len(log)}")
    else:
        with stages(reporter):
            result = identify(log, cfg, args.method)
    _report(result, args.json, args.plot, cfg)
    if reporter is not None:
        reporter.stage("done")
    return 0


def _cmd_validate(args) -> int:
    cfg = _config_of(args)
    _check_plot(args.plot)
    for p, option in ((args.json, "--json"), (args.plot, "--plot")):
        _check_new(p, args.force, option)
    check_distinct_outputs((args.json, args.plot))
    log_path = _log_path(args, cfg)
    check_outputs_spare_inputs([("--json", args.json), ("--plot", args.plot)],
                               [("log", log_path), ("configuration", cfg.source), ("--parameters file", args.parameters)])
    log = read_log(log_path, cfg.log)
    try:
        params = json.loads(Path(args.parameters).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ServoidError(f"--parameters {args.parameters!r} does not exist; give the JSON written by servoid identify --json") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ServoidError(f"--parameters {args.parameters!r} cannot be read: {exc}") from None
    except json.JSONDecodeError as exc:
        raise ServoidError(f"--parameters {args.parameters!r} is not valid JSON: {exc}") from None
    if not isinstance(params, dict) or not isinstance(params.get("parameters", params), dict):
        raise ServoidError(f"--parameters {args.parameters!r}: expected {{\"parameters\": {{name: value}}}}")
    res = validate(log, cfg, params.get("parameters", params))
    print(res.table())
    outs = [p for p in (args.json, args.plot) if p]
    # both outputs or neither: an interrupt while the figure was drawn left the JSON behind, which a rerun without
    # --force refused
    with atomic_paths(outs, overwrite=args.force) as tmps:
        tmp = dict(zip(outs, tmps))
        if args.json:
            atomic_write_json(tmp[args.json], res.to_dict())
        if args.plot:
            _save_plot(res.plot(), tmp[args.plot], args.plot)
    for p in outs:
        print(f"wrote {p}")
    return 0


def _cmd_demo(args) -> int:
    cfg = _config(args.example, "--example")
    if cfg.plant.theta is None or cfg.reference is None:
        # a real record's example (emps): "config: reference is missing: simulation needs a [reference] section"
        # asked the user to edit a shipped file
        missing = "plant.theta" if cfg.plant.theta is None else "[reference]"
        raise ServoidError(f"demo --example {args.example}: the demo simulates its plant, and this configuration has "
                           f"no {missing} (a recorded log's configuration); identify its log instead: servoid "
                           f"identify --example {args.example}, or give a configuration with the true parameters "
                           "and a reference")
    _check_out(args.out)
    out = Path(args.out)
    # the outputs are named by the example (or the config file's name without .toml) and always go into --out: a
    # config's path used to be joined to --out as given (an absolute path wrote beside the config, outside --out)
    name = Path(args.example).name.removesuffix(".toml")
    paths = (out / f"{name}.json", out / f"{name}.png")
    for p in paths:
        _check_new(str(p), args.force)
    ensure_writable_dir(out, option="--out")
    t0 = time.perf_counter()
    log = simulate(cfg)
    t1 = time.perf_counter()
    result = identify(log, cfg)
    t2 = time.perf_counter()
    print(f"{name}: simulated {len(log)} samples in {t1 - t0:.2f} s, identified in {t2 - t1:.2f} s")
    print(result.table())
    with atomic_paths(paths, overwrite=args.force) as (tmp_json, tmp_png):      # both files or neither
        atomic_write_json(tmp_json, to_json_dict(result, cfg))
        _save_plot(result.plot(), tmp_png, paths[1])
    print(f"wrote {paths[0]}")
    print(f"wrote {paths[1]}")
    return 0


def _cmd_reproduce(args) -> int:
    from .experiments.report import reproduce

    reproduce(args.out, quick=args.quick, cores=args.cores, readme=args.update_readme, force=args.force,
              progress=_stderr(args))
    return 0


def _cmd_bench(args) -> int:
    from .experiments.bench import run_bench

    _check_new(args.json, args.force, "--json")
    run_bench(trials=args.trials, cores=args.cores, json_path=args.json, readme=args.update_readme,
              progress=_stderr(args))
    return 0


def _cmd_sweep(args) -> int:
    from .experiments.montecarlo import SweepSpec, run_sweep, summarize, trial_results

    cfg = _config(_config_given(args))

    def floats(text, name):
        if text is None:
            return (None,)
        try:
            return tuple(float(v) for v in text.split(","))
        except ValueError:
            raise ServoidError(f"--{name} {text!r}: give comma-separated numbers, e.g. 0,1e-4") from None

    ppr = floats(args.encoder_ppr, "encoder-ppr")
    _check_out(args.out)
    outs = [args.history] + ([str(Path(args.out) / n) for n in ("sweep.csv", "sweep.json", "trials.csv", "sweep.png")]
                             if args.out else [])
    for p in outs:
        _check_new(p, args.force)
    check_distinct_outputs(outs)            # --history out/sweep.csv: named before the trials run
    spec = SweepSpec(cfg.raw, trials=args.trials, seed=args.seed, noise_std=floats(args.noise_std, "noise-std"),
                     encoder_ppr=ppr, resolution=floats(args.resolution, "resolution"), perturb=args.perturb, method=args.method or cfg.identifier.method,
                     every=args.every,
                     keep_history=bool(args.history))
    if args.trial is not None:
        return _sweep_trial(spec, args)
    # a folder that cannot be written is named before the trials run, not after them
    if args.out:
        ensure_writable_dir(args.out, option="--out")
    if args.history:
        ensure_writable_dir(Path(args.history).parent, option="--history's folder")
    res = run_sweep(spec, cores=args.cores, dask=args.dask, progress=_stderr(args))
    table = summarize(res)
    print(table.to_text())
    print(table.note)
    if not outs[1:] and not args.history:
        return 0
    # every output of the run or none (an interrupt while the figure is drawn left the CSV and JSON files
    # behind, which a rerun without --force then refused to overwrite)
    with atomic_paths(outs[1:] + ([args.history] if args.history else []), overwrite=args.force) as tmps:
        if args.out:
            csv_tmp, json_tmp, trials_tmp, png_tmp = tmps[:4]
            atomic_write_text(csv_tmp, table.to_csv())
            atomic_write_text(json_tmp, table.to_json())
            atomic_write_text(trials_tmp, trial_results(res).to_csv())
            from .plotting.sweep import plot_sweep

            _save_plot(plot_sweep(res), png_tmp, outs[4])
        if args.history:
            import io

            import numpy as np

            buf = io.BytesIO()
            np.savez_compressed(buf, history=np.array([r.history for r in res.trials]),
                                theta_true=np.array([r.theta_true for r in res.trials]),
                                cell=np.array([r.cell for r in res.trials]), every=spec.every,
                                # which column is which parameter, and the rows' times: the file held neither
                                parameters=np.array(res.parameters), sample_time=cfg.simulation.sample_time)
            atomic_write_bytes(tmps[-1], buf.getvalue())
    if args.out:
        print(f"wrote {Path(args.out)}/sweep.csv, sweep.json, trials.csv, sweep.png")
    if args.history:
        print(f"wrote {args.history}: estimates every {spec.every} samples for {len(res.trials)} trials")
    return 0


def _trial_index(text: str, cells: int) -> tuple[int, int]:
    """``--trial [CELL:]INDEX``: the cell (0 where the grid has one) and the trial, as ``trials.csv`` numbers them."""
    parts = text.split(":")
    try:
        if len(parts) > 2 or (len(parts) == 1 and cells > 1):
            raise ValueError
        cell, index = (int(v) for v in parts) if len(parts) == 2 else (0, int(parts[0]))
    except ValueError:
        form = "CELL:INDEX, e.g. 1:137" if cells > 1 else "INDEX (or 0:INDEX), e.g. 137"
        raise ServoidError(f"--trial {text!r}: give {form}, the 'cell' and 'trial' columns of trials.csv (this grid "
                           f"has {cells} cell{'s' if cells > 1 else ''})") from None
    return cell, index


def _sweep_trial(spec, args) -> int:
    """``servoid sweep ... --trial [CELL:]INDEX --out DIR``: one trial again, its record and configuration written."""
    import tomli_w

    from .experiments.montecarlo import STATUS_TEXT, cell_label, run_trial, trial_record

    cells = spec.cells()
    cell, index = _trial_index(args.trial, len(cells))
    if not args.out:
        raise ServoidError(f"--trial {args.trial}: give --out DIR, the folder its record (trial-{cell}-{index}.csv) and "
                           f"configuration (trial-{cell}-{index}.toml) are written to")
    if args.history:
        raise ServoidError(f"--history {args.history}: not with --trial (one trial writes its record and "
                           "configuration; identify --json gives its estimates' history)")
    stem = Path(args.out) / f"trial-{cell}-{index}"
    outs = [f"{stem}.csv", f"{stem}.toml"]
    for p in outs:
        _check_new(p, args.force)
    ensure_writable_dir(args.out, option="--out")
    log, raw = trial_record(spec, cell, index)
    res = run_trial(spec, cell, index)
    names = list(raw["plant"]["parameters"])
    label = cell_label(cells[cell])
    print(f"sweep trial {index} of cell {cell} ({label}), seed {spec.seed}, method {spec.method}: "
          f"{STATUS_TEXT[res.status]}")
    for name, true, est in zip(names, res.theta_true, res.theta):
        err = 100.0 * (est - true) / abs(true) if true != 0 else float("nan")
        print(f"   {name:<12} true {true:<14.8g} estimate {est:<14.8g} error {err:+.4g} %")
    header = (f"# sweep trial {index} of cell {cell} ({label}) of {spec.trials} trials, seed {spec.seed}, "
              f"written by servoid sweep --trial from {_config_given(args)}\n"
              f"# [plant] theta: the trial's true parameters; its record is {stem.name}.csv (simulating this file "
              "draws other noise)\n"
              "# the sweep's trials ran without the assessment: uncertainty = \"none\" and weights = \"rule\" under "
              "[identifier] give its estimates to the last bit\n")
    # the record as servoid writes it: the configuration's own [log] (a logger's column names) would not read it
    raw["log"] = {"path": str(Path(outs[0]).resolve())}
    with atomic_paths(outs, overwrite=args.force) as (csv_tmp, toml_tmp):
        log.to_csv(csv_tmp)
        atomic_write_text(toml_tmp, header + tomli_w.dumps(raw))
    print(f"wrote {outs[0]} ({len(log)} samples) and {outs[1]}; study it with: servoid identify {outs[0]} -c {outs[1]}")
    return 0


def _cmd_tune(args) -> int:
    import tomli_w

    from .experiments.tuning import tune

    cfg = _config_of(args)
    _check_new(args.output, args.force, "-o")
    log_path = _log_path(args, cfg)
    # (-o over the configuration itself is allowed: the tuned file, written whole and atomically, replaces it)
    check_outputs_spare_inputs([("-o", args.output)], [("log", log_path)])
    log = read_log(log_path, cfg.log)
    res = tune(log, cfg, budget=args.budget, twins=args.twins, method=args.method, cores=args.cores,
               progress=_stderr(args))
    print(res.table.to_text())
    print(res.table.note)
    b = res.best
    other = cfg.identifier.method != args.method
    if other:
        # an rls configuration's 'as configured' row is scored, and written, as --method's: "the written config is the
        # given one" hid the method it now names
        print(f"note: the config's [identifier] method is {cfg.identifier.method!r}; tune scores 'as configured' and "
              f"writes the config with method = {args.method!r} (--method)")
    if b["configured"]:
        # (without -o nothing is written: "the written config" named a file that was not there)
        kept = "the written config is the given one" if args.output else "the configuration as given stands"
        print(f"best: the configuration as given (worst error on twins {b['score']:.3g} %); no candidate beats it, "
              f"so {kept}" + (f" with method = {args.method!r}" if other else ""))
    else:
        k1, k2 = ("m1", "m2") if args.method == "proposed" else ("kappa1", "kappa2")
        print(f"best: window {b['window']:g} s, {k1} = {b['m1']:g}, {k2} = {b['m2']:g} (worst error on twins "
              f"{b['score']:.3g} %, the configuration as given {b['given']:.3g} %)")
    for w in res.first_warnings:
        # the twins are the first estimate in the configured loop: what its batch LS says of the record (a load that
        # changed mid-record: its residual 144 times its twins') says how far the twins are from the machine
        print(f"warning: the first estimate (the batch LS the twins are built from): {w}")
    tol = float(cfg.identifier.tolerance)
    if b["score"] > tol:
        # the best of the grid can still be far off (a user's joint: 36.6 % on the twins); "best" alone read as good
        from .experiments.tuning import candidate_grid

        # only what is left to try: "a larger --budget" where the whole grid already ran, "the default derivative
        # source" to a configuration on it
        tries = (["a larger --budget (this one scored "
                  f"{len(candidate_grid(args.budget, log.sample_time, args.method))} of the grid's "
                  f"{len(candidate_grid(sys.maxsize, log.sample_time, args.method))} candidates)"]
                 if args.budget < len(candidate_grid(sys.maxsize, log.sample_time, args.method)) else [])
        if cfg.identifier.differentiator.kind != "auto":
            tries.append("the default derivative source (no [identifier.differentiator] kind)")
        tries += ["another method", "a longer or more exciting record (a reference with more amplitudes and "
                  "frequencies)"]
        print(f"warning: the best choice is still {b['score']:.3g} % off on the twins, above the tolerance of {tol:g} "
              "% ([identifier] tolerance): no candidate identifies this loop well; try " + ", ".join(tries[:-1])
              + ", or " + tries[-1])
    if args.output:
        raw = copy.deepcopy(res.raw)
        # the log it was tuned on (a LOG given beside a config's [log] path wrote the config's path: identify -c
        # tuned.toml then read another record than the one tuned on), resolved so that it is found from any folder
        raw.setdefault("log", {})["path"] = str(Path(log_path).resolve())
        text = f"# written by servoid tune from {cfg.source} on {Path(log_path).resolve()}\n" + tomli_w.dumps(raw)
        atomic_write_text(args.output, text)
        print(f"wrote {args.output}")
    return 0


def _cmd_zoo(args) -> int:
    from .experiments.zoo import DEFAULT_METHODS, FAMILIES, ZOO_FILES, run_zoo, write_zoo

    methods = tuple(m.strip() for m in args.methods.split(",")) if args.methods else DEFAULT_METHODS
    families = tuple(f.strip() for f in args.families.split(",")) if args.families else None
    if args.plants < 1:
        raise ServoidError(f"--plants {args.plants}: give at least 1 plant")
    _check_seed(args.seed)
    try:
        lo, hi = (float(v) for v in args.duration.split(","))
    except ValueError:
        raise ServoidError(f"--duration {args.duration!r}: give 'lo,hi' in seconds, e.g. 20,30") from None
    if not 0 < lo <= hi:
        raise ServoidError(f"--duration {args.duration!r}: give 0 < lo <= hi seconds")
    try:
        zlo, zhi = (float(v) for v in args.damping.split(","))
    except ValueError:
        raise ServoidError(f"--damping {args.damping!r}: give 'lo,hi', the loops' damping ratio, e.g. 0.4,1") from None
    if not 0 <= zlo <= zhi:
        raise ServoidError(f"--damping {args.damping!r}: give 0 <= lo <= hi (e.g. 0.02,0.3 for lightly damped loops)")
    _check_out(args.out)
    if args.out:
        for f in ZOO_FILES:
            _check_new(str(Path(args.out) / f), args.force)
        # named before the plants run (a read-only --out ran the whole zoo, then failed writing)
        ensure_writable_dir(args.out, option="--out")
    bar = Progress(args.plants, "zoo", unit="plants", stream=_stderr(args))
    try:
        res = run_zoo(plants=args.plants, seed=args.seed, methods=methods, cores=args.cores, dask=args.dask,
                      families=families or tuple(FAMILIES), duration=(lo, hi), damping=(zlo, zhi),
                      velocity_source=args.velocity_source, reference=args.reference, progress=bar.advance)
    finally:
        bar.close()
    print(res.summary().to_text())
    print(res.summary().note)
    print()
    print(res.family_table().to_text())
    print(f"{args.plants} plants, {len(methods)} methods and 2 oracles in {res.seconds:.1f} s")
    if args.out:
        write_zoo(res, args.out)
        print(f"wrote {args.out}/" + ", ".join(ZOO_FILES))
    return 0


def _cmd_load_change(args) -> int:
    from .experiments.load_change import DEFAULT_METHODS, LOAD_CHANGE_FILES, run_load_change, write_load_change

    if args.config is not None:
        # a user's config was refused as 'unrecognized arguments', which named no other way
        raise ServoidError(f"load-change {args.config}: load-change takes no config, it studies the servo benchmark "
                           "and --plants zoo plants; for your own plant give its config [simulation] change_time and "
                           "change_theta (the parameters after the change: theta / F for an inertia times F) and "
                           "[identifier.change] enabled = true, then run 'servoid simulate' and 'servoid identify', or 'servoid "
                           "sweep' (docs/load-change.md)")
    methods = tuple(m.strip() for m in args.methods.split(",")) if args.methods else DEFAULT_METHODS
    if args.plants < 0:
        raise ServoidError(f"--plants {args.plants}: give 0 or more zoo plants (the servo benchmark always runs)")
    _check_seed(args.seed)
    _check_out(args.out)
    if args.out:
        for f in LOAD_CHANGE_FILES:
            _check_new(str(Path(args.out) / f), args.force)
        ensure_writable_dir(args.out, option="--out")
    bar = Progress(args.plants + 1, "load-change", unit="plants", stream=_stderr(args))
    try:
        res = run_load_change(plants=args.plants, seed=args.seed, methods=methods, factor=args.factor,
                              cores=args.cores, progress=bar.advance)
    finally:
        bar.close()
    table = res.summary()
    print(table.to_text())
    print(table.note)
    print(f"the servo benchmark and {args.plants} zoo plants, {len(methods)} methods, in {res.seconds:.1f} s")
    if args.out:
        write_load_change(res, args.out)
        print(f"wrote {args.out}/" + ", ".join(LOAD_CHANGE_FILES))
    return 0


def _sample_time(args, cfg) -> float:
    logged = getattr(getattr(cfg, "log", None), "sample_time", None)
    h = args.sample_time if args.sample_time is not None else (logged if logged is not None
                                                                else cfg.simulation.sample_time)
    if not (h > 0):
        raise ServoidError(f"--sample-time {h!r}: give the machine's sample time in seconds (> 0)")
    return float(h)


def _cmd_live(args) -> int:
    cfg = _config(args.config)
    method = args.method or cfg.identifier.method
    if method not in LIVE_METHODS:
        # before: "config: identifier.method = 'batch-ls'" also for --method batch-ls, which the config did not say
        where = f"--method {method}" if args.method else f"the config's [identifier] method = {method!r}"
        raise ServoidError(f"{where}: servoid live runs an on-line method, one of {', '.join(LIVE_METHODS)}"
                           + ("" if args.method else "; give one with --method") + " (batch-ls needs the whole "
                           "record: record the stream and run servoid identify on it)")
    _check_out(args.out)
    out = Path(args.out)
    result_path, ck = out / "result.json", out / "checkpoint.npz"
    if args.resume:
        if not ck.exists():
            raise ServoidError(f"--resume: {str(ck)!r} does not exist; run without --resume first (or give the "
                               "--out of the run to continue)")
    else:
        for p in (result_path, ck):
            if p.exists() and not args.force and not p.is_dir():
                raise ServoidError(f"{str(p)!r} exists (an earlier run in --out {str(out)!r}, ended or killed): pass "
                                   "--resume to continue it from its checkpoint, --force to start afresh over it, or "
                                   "give another --out")
            _check_new(str(p), args.force)
    for name in ("samples", "checkpoint_every"):
        if getattr(args, name) < 0:
            raise ServoidError(f"--{name.replace('_', '-')} {getattr(args, name)}: give a whole number >= 0 (0: no limit)")
    for name in ("idle_timeout", "stall"):
        if not getattr(args, name) >= 0:
            raise ServoidError(f"--{name.replace('_', '-')} {getattr(args, name)}: give seconds >= 0 (0: off)")
    if args.window < 1:
        raise ServoidError(f"--window {args.window}: give a reordering window of at least 1 sample")
    h = _sample_time(args, cfg)
    if args.window * h > MAX_WINDOW_SECONDS:
        # before: --window 10000000 at 2 kHz held every sample after one lost sample until the end of the stream
        raise ServoidError(f"--window {args.window}: a gap would hold the samples after it for {args.window * h:.4g} s "
                           f"of the stream (window x sample time {h:g} s), while nothing is identified; give at most "
                           f"{int(MAX_WINDOW_SECONDS / h)} ({MAX_WINDOW_SECONDS:g} s), e.g. the default 64")
    session = LiveSession(cfg, method, h, window=args.window, limit=args.samples,
                          origin="--sample-time" if args.sample_time is not None else None)
    if args.resume:
        try:
            nxt = session.load(ck)
        except ServoidError as exc:
            # without --resume, --out's result.json and checkpoint.npz are refused unless --force: the refusal's
            # "start afresh without --resume" led to "... exists: pass --resume ..., --force ..." (and back)
            raise ServoidError(str(exc).replace(
                "start afresh without --resume",
                f"start afresh with --force in place of --resume (it overwrites the result.json and checkpoint.npz in "
                f"--out {str(out)!r}), or give another --out")) from None
        if session.done:
            # before: the run waited for the machine, then ended at its first datagram with nothing processed
            raise ServoidError(f"--samples {args.samples}: the checkpoint {str(ck)!r} has received {session.received} "
                               f"samples already (--samples counts a resumed run's earlier ones too); give more than "
                               f"{session.received}, or 0 for no limit")
        print(f"resumed from {ck} at sample {session.samples} (next sequence number {nxt})", flush=True)
    server = LiveServer(session, args.listen, out, http=args.http, publish=args.publish,
                        checkpoint_every=args.checkpoint_every, idle_timeout=args.idle_timeout, stall=args.stall,
                        say=lambda text: print(text, flush=True))
    with _signals_end_the_run() as signals:
        try:
            print("warming up the identifier (its compiled kernels load)", flush=True)
            with signals.deferred():
                # the kernels compile here (seconds on a cold cache); a signal is held until the step it lands in
                # returns (raised inside numba's dispatcher it came out as a SystemError)
                warm_up(cfg, method, h, stop=signals.pending)
            result = asyncio.run(server.run())
        except _Stopped as exc:
            # a signal before the receiver took the signals over (the warm-up): the run ends as on any signal
            server.reason = f"signal {exc.args[0]}"
            result = server.finish()
    res = session.result_table()
    print(res)
    counts = ", ".join(f"{k} {result[k]}" for k in ("samples", "received", "dropped", "duplicates", "reordered",
                                                    "malformed"))
    counts += "".join(f", {k} {result[k]}" for k in ("late", "strays", "buffer_drops") if result[k])
    if result["outages"]:
        counts += f", outages {result['outages']} ({result['outage_samples']} of the dropped)"
    print(f"ended: {server.reason}; {counts}")
    print(f"wrote {result_path} and {ck}")
    if session.malformed_reasons:
        print(f"servoid live: {session.malformed} malformed datagrams, samples or lines; the last "
              f"{len(session.malformed_reasons)} reasons: " + "; ".join(session.malformed_reasons), file=sys.stderr)
    if not session.received_here:
        print(f"servoid: error: {session.nothing_received()}", file=sys.stderr)
        return 2
    if not session.started:
        print(f"servoid: error: {session.never_started()}", file=sys.stderr)
        return 2
    return 0


class _Stopped(BaseException):
    """SIGINT or SIGTERM before the receiver's loop handles them (a BaseException, as KeyboardInterrupt: nothing on
    the way, numba's compiler included, takes it for an error of its own)."""


class _signals_end_the_run:
    """While the run starts (the warm-up, the loop's start), SIGINT and SIGTERM raise :class:`_Stopped`, so that
    the run ends as on any signal (``result.json`` and the checkpoint written), not with a traceback; the
    receiver's loop installs its own handlers while it runs."""

    def __enter__(self):
        import signal

        def stop(signum, frame):
            if not self.fired:                  # once: a second signal while the run ends is ignored
                self.fired = True
                if self._defer:
                    self._held = signal.Signals(signum).name
                    return
                raise _Stopped(signal.Signals(signum).name)

        self.fired = False
        self._defer, self._held = False, None
        self._old = {}
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                self._old[sig] = signal.signal(sig, stop)
            except (ValueError, OSError):      # pragma: no cover - not the main thread
                pass
        return self

    def __exit__(self, *exc):
        import signal

        for sig, old in self._old.items():
            signal.signal(sig, old)
        return False

    def pending(self) -> bool:
        """Whether a signal is being held (:meth:`deferred`)."""
        return self._held is not None

    @contextlib.contextmanager
    def deferred(self):
        """Inside: a signal is held instead of raised (compiled code on the way, numba's dispatcher, would turn the
        exception into a SystemError); on leaving, a held one raises :class:`_Stopped`."""
        self._defer = True
        try:
            yield
        finally:
            self._defer = False
        if self._held is not None:
            raise _Stopped(self._held)


def _cmd_replay(args) -> int:
    _check_seed(args.seed)
    cfg = _config(args.config)
    log = read_log(args.log, cfg.log)
    rv = log.reference_velocity_or_zeros(cfg.controller.reference_velocity)
    speed = args.speed.strip().lower()
    try:
        speed = float("inf") if speed == "max" else float(speed)
    except ValueError:
        raise ServoidError(f"--speed {args.speed!r}: give a factor of real time (e.g. 1, 10) or 'max'") from None
    to = parse_udp(args.to, "--to", destination=True)
    # the sample time servoid live takes from this config without --sample-time
    logged = getattr(getattr(cfg, "log", None), "sample_time", None)
    warning = rate_warning(log.sample_time, logged if logged is not None else cfg.simulation.sample_time,
                           "[log]" if logged is not None else "[simulation]")
    if warning:
        print(f"servoid replay: warning: {warning}", file=sys.stderr, flush=True)
    counts = replay(log, rv, to, speed=speed, drop=args.drop, duplicate=args.duplicate,
                    reorder=args.reorder, garbage=args.garbage, seed=args.seed, start=args.start, batch=args.batch,
                    fmt=args.format)
    print(replay_summary(counts))
    return 0


def _cmd_examples(args) -> int:
    for name in examples():
        print(f"{name:<24}{example_path(name)}")
    return 0


#: A negative number as an option's value: argparse's own pattern (``-1``, ``-0.5``) missed an exponent (``-1e-4``),
#: a list (``-1,5``) and ``-inf``, read them as an unknown option and said "--noise-std: expected one argument".
_NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+|inf|nan)([eE][-+]?\d+)?(,[-+.\deEinfa]*)*$", re.IGNORECASE)


class _Parser(argparse.ArgumentParser):
    """The command line's parser (and its sub-commands'): a value such as ``--noise-std -1e-4`` reaches the option,
    whose check then names it ("--noise-std -0.0001: give standard deviations >= 0")."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_NUMBER

    def error(self, message):
        # before: "one of the arguments -c/--config --example is required", and nothing on where a user with a log of
        # their own, not a checkout with its examples/ beside it, gets a configuration
        if "-c/--config" in message and "required" in message:
            message += (" (a TOML file: how the log is read, the plant's model and the loop; start from a shipped "
                        "example: servoid examples lists them with their files, copy one and edit it, or give an "
                        "example's name)")
        super().error(message)


def _config_arguments(p) -> None:
    """The configuration of ``simulate`` and ``sweep``: positional as ever, or ``-c/--config`` as every other command
    takes it (``servoid simulate -c axis.toml -o log.csv`` read "unrecognized arguments: -c")."""
    p.add_argument("config", nargs="?", default=None, help="config file or example name (or -c)")
    p.add_argument("-c", "--config", dest="config_option", default=None, metavar="CONFIG",
                   help="the same, as identify, validate and tune take it")


def _config_given(args) -> str:
    """The configuration named by :func:`_config_arguments`' positional or ``-c``; refused when neither or two
    different ones are given."""
    pos, opt = args.config, args.config_option
    if pos is None and opt is None:
        raise ServoidError(f"servoid {args.command}: give the configuration, a file or an example's name "
                           f"(servoid {args.command} servo-benchmark ..., or -c servo-benchmark)")
    if pos is not None and opt is not None and pos != opt:
        raise ServoidError(f"servoid {args.command}: two configurations given, {pos!r} and -c {opt!r}; give one")
    return opt if pos is None else pos


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="servoid", description=DESCRIPTION)
    ap.add_argument("--version", action="version", version=f"servoid {__version__}")
    sub = ap.add_subparsers(dest="command", required=True)

    p = sub.add_parser("reproduce", help="regenerate the paper's tables, figures and claims (report.md/html)")
    p.add_argument("--out", default="servoid-report", help="output folder (default: servoid-report)")
    p.add_argument("--quick", action="store_true", help="shorter runs (8 s instead of 20 s), under a minute")
    p.add_argument("--cores", type=int, default=None, help="worker processes, at least 1 (default: all cores)")
    p.add_argument("--update-readme", default=None, metavar="README", help="rewrite the README's generated tables")
    p.add_argument("--force", action="store_true", help="overwrite an existing report in --out")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(func=_cmd_reproduce)

    p = sub.add_parser("demo", help="simulate a shipped example and identify it",
                       description="Simulate a shipped example (or a configuration with its true parameters and a "
                                   "reference), identify it with its configured method, print the table and write "
                                   "NAME.json (the result, as identify --json) and NAME.png (the estimate plot) "
                                   "into --out, NAME being the example's (a configuration file's name without .toml).")
    p.add_argument("--example", default="servo-benchmark", help="example name or configuration file (default: "
                   "servo-benchmark)")
    p.add_argument("--out", default="servoid-out", help="folder for NAME.json and NAME.png (default: servoid-out)")
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    p.set_defaults(func=_cmd_demo)

    p = sub.add_parser("simulate", help="simulate a configuration and write its log as CSV")
    _config_arguments(p)
    p.add_argument("-o", "--output", required=True, help="the log to write (CSV)")
    p.add_argument("--force", action="store_true", help="overwrite an existing output")
    p.set_defaults(func=_cmd_simulate)

    p = sub.add_parser("identify", help="identify a plant from a log", epilog=METHODS_EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("log", nargs="?", default=None, help="the log (default: the config's [log] path)")
    cfg_group = p.add_mutually_exclusive_group(required=True)
    cfg_group.add_argument("-c", "--config", help="config file or example name")
    cfg_group.add_argument("--example", help="a shipped example with its own log, e.g. emps")
    p.add_argument("--method", choices=METHODS, default=None, metavar="METHOD",
                   help="identification method (default: the config's [identifier] method, else proposed); "
                        "one of the methods listed below")
    p.add_argument("--json", default=None, help="write the result as JSON")
    p.add_argument("--plot", default=None, help="write the estimate trajectories as PNG, PDF or SVG (by the suffix)")
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    p.add_argument("--checkpoint", default=None, metavar="FILE.npz", help="write the identifier's state here")
    p.add_argument("--checkpoint-every", type=_samples_every, default=0, metavar="N",
                   help="... every N samples (and at the end)")
    p.add_argument("--resume", default=None, metavar="FILE.npz", help="continue from a checkpoint of the same config")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr (given for a record of 100000 samples "
                                                        "or more: its stages, each with the time elapsed since "
                                                        "the command started)")
    p.set_defaults(func=_cmd_identify)

    p = sub.add_parser("validate", help="re-simulate identified parameters in the known loop, driven by a log")
    p.add_argument("log", nargs="?", default=None, help="the log (default: the config's [log] path)")
    cfg_group = p.add_mutually_exclusive_group(required=True)
    cfg_group.add_argument("-c", "--config", help="config file or example name")
    cfg_group.add_argument("--example", help="a shipped example with its own log, e.g. emps")
    p.add_argument("--parameters", required=True,
                   help="JSON with {\"parameters\": {name: value}} (servoid identify --json), exactly the plant's names")
    p.add_argument("--json", default=None, help="write the verdict (explained, verdict, unexplained), the errors, the "
                   "warnings and the parameters as JSON")
    p.add_argument("--plot", default=None, help="write the log against the re-simulation as PNG, PDF or SVG (by the "
                   "suffix)")
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    p.set_defaults(func=_cmd_validate)

    p = sub.add_parser("bench", help="measure speed on this machine (ns per sample, Monte Carlo throughput)")
    p.add_argument("--trials", type=int, default=40, help="Monte Carlo trials per measurement (default 40)")
    p.add_argument("--cores", type=int, default=None, help="largest number of worker processes, at least 1 (default: all cores)")
    p.add_argument("--json", default=None, help="also write the numbers as JSON")
    p.add_argument("--update-readme", default=None, metavar="README", help="rewrite the README's speed table")
    p.add_argument("--force", action="store_true", help="overwrite an existing --json")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(func=_cmd_bench)

    p = sub.add_parser("sweep", help="Monte Carlo: N trials of simulate-and-identify, locally or on Dask",
                       epilog=METHODS_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    _config_arguments(p)
    p.add_argument("--trials", type=int, default=100, help="trials per cell of the grid (default 100)")
    p.add_argument("--seed", type=int, default=0, help="seed of every trial's random generator (default 0)")
    p.add_argument("--noise-std", default=None, help="comma-separated noise levels (default: the config's)")
    p.add_argument("--encoder-ppr", default=None, help="comma-separated encoder resolutions in counts per revolution "
                   "after quadrature (4096 for 1024 lines), a step of 2 pi / ppr rad (default: the config's)")
    p.add_argument("--resolution", default=None, help="comma-separated sensor steps in the position's units, e.g. metres "
                   "for a linear axis (instead of --encoder-ppr)")
    p.add_argument("--perturb", type=float, default=0.0, help="relative std of the true parameters (default 0); each factor 1 + P z is drawn inside (0, 2), so "
                        "no parameter changes sign")
    p.add_argument("--method", default=None, choices=METHODS, metavar="METHOD",
                   help="identification method (default: the config's [identifier] method, else proposed); one of "
                        "the methods listed below")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--cores", type=int, default=None, help="local worker processes, at least 1 (default: all cores)")
    where.add_argument("--dask", default=None, metavar="ADDRESS", help="a Dask scheduler address, or 'local'")
    p.add_argument("--out", default=None, help="folder for sweep.csv/json, trials.csv, sweep.png")
    p.add_argument("--every", type=int, default=10, help="keep one estimate per N samples (default 10)")
    p.add_argument("--history", default=None, metavar="FILE.npz", help="write the decimated estimate histories")
    p.add_argument("--trial", default=None, metavar="[CELL:]INDEX",
                   help="run one trial again (the 'cell' and 'trial' columns of trials.csv, with the same grid and "
                        "--seed) and write its record and configuration to --out as trial-CELL-INDEX.csv and .toml, "
                        "to study it with identify")
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    p.add_argument("--quiet", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser("tune", help="choose the differentiator window and the gains on simulated twins of a log")
    p.add_argument("log", nargs="?", default=None, help="the log (default: the config's [log] path)")
    cfg_group = p.add_mutually_exclusive_group(required=True)
    cfg_group.add_argument("-c", "--config", help="config file or example name")
    cfg_group.add_argument("--example", help="a shipped example with its own log, e.g. emps")
    p.add_argument("--budget", type=int, default=24, help="number of candidates (default 24)")
    p.add_argument("--twins", type=int, default=2, help="twins per candidate (default 2); their sensor noise is drawn from [sensor] seed, so a rerun "
                        "gives the same choice")
    p.add_argument("--method", default="proposed", choices=("proposed", "matched"),
                   help="whose gains to tune: proposed (default) or matched (the matched-weight variant)")
    p.add_argument("--cores", type=int, default=None, help="worker processes, at least 1 (default: all cores)")
    p.add_argument("-o", "--output", default=None, help="write the tuned config (TOML)")
    p.add_argument("--force", action="store_true", help="overwrite an existing --output")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(func=_cmd_tune)

    p = sub.add_parser("zoo", help="randomized plants no example holds: every method with its defaults, two oracles")
    p.add_argument("--plants", type=int, default=48, help="number of plants (default 48)")
    p.add_argument("--seed", type=int, default=2, help="seed of the draw (default 2, the report's test seed)")
    p.add_argument("--methods", default=None, help=f"comma-separated methods (default: {', '.join(ZOO_DEFAULT_METHODS)}; "
                        "proposed-corrected is what proposed runs as, add it to run it by its name)")
    p.add_argument("--families", default=None, help="comma-separated plant families (default: all; docs/zoo.md)")
    p.add_argument("--duration", default="20,30", help="range of record lengths in seconds, 'lo,hi' (default 20,30)")
    p.add_argument("--damping", default="0.4,1", help="range of the loops' damping ratio, 'lo,hi' (default 0.4,1)")
    p.add_argument("--velocity-source", default=None, choices=list(VELOCITY_SOURCES),
                   help="the velocity the loops' PD law reads (default: the exact state; 'difference': the encoder "
                        "differentiated, as a drive does)")
    p.add_argument("--reference", default="named", choices=list(ZOO_REFERENCE_MODES),
                   help="how the identifications see the reference: 'named' (default), the drawn sines in "
                        "[reference]; 'recorded', no [reference], as a real log's column (the defaults read its sines)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--cores", type=int, default=None, help="local worker processes, at least 1 (default: all cores)")
    where.add_argument("--dask", default=None, metavar="ADDRESS", help="a Dask scheduler address, or 'local'")
    p.add_argument("--out", default=None, help="folder for summary.md/csv, zoo.csv/json, plants.json, zoo.png")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    p.set_defaults(func=_cmd_zoo)

    p = sub.add_parser("load-change", help="inertia multiplied mid-run: how fast each method re-converges, "
                                           "with and without [identifier.change], and against an oracle re-seeded "
                                           "with the true values (docs/load-change.md)",
                       description="A study of the servo benchmark and --plants random zoo plants, not of a config: "
                                   "for your own plant, give its config [simulation] change_time and change_theta "
                                   "(the parameters after the change: theta / F for an inertia times F) and "
                                   "[identifier.change] enabled = true, then run simulate and identify, or sweep (judged against "
                                   "change_theta).")
    p.add_argument("config", nargs="?", default=None, help=argparse.SUPPRESS)
    p.add_argument("--plants", type=int, default=14, help="zoo plants besides the servo benchmark (default 14)")
    p.add_argument("--seed", type=int, default=7, help="seed of the zoo draw (default 7, the report's test seed; 5 tuned it)")
    p.add_argument("--methods", default=None, help="comma-separated methods the change detector runs on (default: proposed,rls)")
    p.add_argument("--factor", type=float, default=2.0, help="multiplier of the inertia at mid-run (default 2)")
    p.add_argument("--cores", type=int, default=None, help="worker processes, at least 1 (default: all cores)")
    p.add_argument("--out", default=None, help="folder for load-change.md/csv/json")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    p.set_defaults(func=_cmd_load_change)

    p = sub.add_parser("live", help="identify beside a running machine: samples over UDP (or stdin), a dashboard",
                       epilog=LIVE_METHODS_EPILOG + "\n\nwire format, dashboard and publishing: docs/live.md",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("-c", "--config", required=True, help="config file or example name")
    p.add_argument("--listen", required=True, metavar="udp://HOST:PORT|-",
                   help="where samples arrive: a UDP address (port 0: any free port, printed), or - for CSV lines on "
                        "standard input")
    p.add_argument("--http", default=None, metavar="HOST:PORT",
                   help="serve the dashboard and /api/state here, e.g. 127.0.0.1:8080 (http://HOST:PORT also taken; "
                        "needs servoid[live]; port 0: any free port)")
    p.add_argument("--out", default="servoid-live", help="folder of result.json and checkpoint.npz (default servoid-live)")
    p.add_argument("--samples", type=int, default=0, metavar="N",
                   help="end after N samples received in all, a resumed run's included (default 0: no limit)")
    p.add_argument("--idle-timeout", type=float, default=0.0, metavar="S",
                   help="end after S seconds without data, counted from the first datagram (default 0: never)")
    p.add_argument("--publish", default=None, metavar="udp://HOST:PORT",
                   help="send the estimates as JSON datagrams, PlotJuggler's UDP/JSON form")
    p.add_argument("--checkpoint-every", type=_samples_every, default=0, metavar="N",
                   help="also write the checkpoint every N samples (default 0: only at the end)")
    p.add_argument("--resume", action="store_true", help="continue from --out's checkpoint.npz (same config)")
    p.add_argument("--force", action="store_true", help="overwrite an existing result.json and checkpoint.npz")
    p.add_argument("--method", choices=METHODS, default=None, metavar="METHOD",
                   help="identification method (default: the config's); an on-line method listed below")
    p.add_argument("--sample-time", type=float, default=None, metavar="H",
                   help="the machine's sample time in s (default: the config's [log] sample_time, else its "
                        "[simulation] sample_time)")
    p.add_argument("--window", type=int, default=64, metavar="N",
                   help="reordering window: a gap is given up as loss after N later samples (default 64)")
    p.add_argument("--stall", type=float, default=1.0, metavar="S",
                   help="warn when no data arrive for S seconds (default 1; 0: never)")
    p.set_defaults(func=_cmd_live)

    p = sub.add_parser("replay", help="stream a log over UDP as a machine would, with faults injected (demos, tests)")
    p.add_argument("log", help="the log to stream")
    p.add_argument("-c", "--config", required=True, help="config file or example name (how the log is read)")
    p.add_argument("--to", required=True, metavar="udp://HOST:PORT", help="where servoid live listens")
    p.add_argument("--speed", default="1", metavar="X|max", help="factor of real time, or max (default 1)")
    p.add_argument("--drop", type=float, default=0.0, metavar="P", help="probability a sample is not sent (default 0)")
    p.add_argument("--duplicate", type=float, default=0.0, metavar="P",
                   help="probability a sample is sent twice (default 0)")
    p.add_argument("--reorder", type=float, default=0.0, metavar="P",
                   help="probability a sample is swapped with one 1-3 places later (default 0)")
    p.add_argument("--garbage", type=float, default=0.0, metavar="P",
                   help="probability a malformed datagram precedes a datagram (default 0)")
    p.add_argument("--seed", type=int, default=0, help="seed of the faults' random generator (default 0)")
    p.add_argument("--start", type=int, default=0, metavar="K", help="begin at sample K (sequence number K; default 0)")
    p.add_argument("--batch", type=int, default=None, metavar="N",
                   help="samples per datagram (default: one datagram per ms of machine time; 64 at max speed)")
    p.add_argument("--format", choices=("binary", "json"), default="binary", help="wire form (default binary)")
    p.set_defaults(func=_cmd_replay)

    p = sub.add_parser("examples", help="list the shipped example configurations")
    p.set_defaults(func=_cmd_examples)
    return ap


@contextlib.contextmanager
def _terminate_as_interrupt():
    """Within the block SIGTERM (``kill PID``, a batch system's time limit, ``systemctl stop``) does what Ctrl-C does:
    it is handed to the SIGINT handler of the moment, so that a study's worker processes end with it and no output
    is half-written (a held signal stays held: compiled kernels, the renames of a set of outputs).  It killed the
    process outright: ``servoid sweep --cores 2`` left its two workers waiting for jobs for ever.  Yields a list
    that holds the signal once it came; the main thread only, and the handler before it is restored after."""
    import signal
    import threading

    came = []
    if threading.current_thread() is not threading.main_thread():
        yield came
        return

    def handler(signum, frame):
        came.append(signum)
        on_int = signal.getsignal(signal.SIGINT)
        if callable(on_int):
            on_int(signal.SIGINT, frame)
        else:
            # SIG_IGN too: a command started in the background of a script has SIGINT ignored, not SIGTERM
            raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield came
    finally:
        signal.signal(signal.SIGTERM, previous)


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    terminated: list = []
    try:
        if getattr(args, "cores", None) is not None:
            check_cores(args.cores)                 # every command refuses --cores 0 and below alike, before any work
        with one_blas_thread(), _terminate_as_interrupt() as terminated:
            return args.func(args)
    except ServoidError as exc:
        print(f"servoid: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"servoid: error: {exc.strerror or exc} ({exc.filename or 'output'}); check the path and its "
              "permissions, and the free disk space", file=sys.stderr)
        return 2
    except MemoryError:
        # a run too large for this machine (a huge log or duration) ended in numpy's traceback
        print("servoid: error: out of memory: the run needs more memory than this machine has; use a shorter record "
              "(or log), or fewer --cores", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        if terminated:
            print("servoid: terminated (SIGTERM)", file=sys.stderr)
            return 143
        print("servoid: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
