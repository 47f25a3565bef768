"""Resonance tracking on the virtual bench, held to the plant's truth (issue 13's must-shows).

The tracker is measured against `Plant.true_resonance_Hz` (the phase resonance at the
plant's instantaneous state and drive; docs/decisions/0013-resonance-tracking.md), an
adaptive sweep's fit against what it reports: the natural frequency of small vibrations
under the drive (`Plant.natural_frequency_Hz`, recorded at every block) at the fit's
stated time (`ResonanceFit.reference_time_s`; docs/decisions/0030-sweep-regression-and-
f-r-at-a-stated-time.md). Long: `labrig bench --only tracking` takes 15–30 min on the shared
machine. Charts go to the results folder's images/ (track-*.png).

- one sweep (quick): an adaptive sweep at 2150 V against the truth at its stated time.
- short ramp (quick): 1000 → 2500 V at 20 V/s, its lock fraction and error.
- ramp: `labrig track --sim --ac-V 150 --ramp 1000:4000@20 --bandwidth-Hz 1`, its lock
  fraction, its error against the truth, its replay, and its f_r at 1150/2150/3150 V against
  adaptive stepped sweeps there, each corrected for its own creep by the model and the
  sweep's taken to the drive's amplitude by its own hardening term (the tracker locks on
  the phase resonance at the drive, the fit reports f_r at vanishing amplitude).
- creep: a DC step 1000 → 3000 V held 120 s.
- map: a Fig. 3 map at 21 voltages 1–4 kV by one ramp, against 21 adaptive sweeps, in DAQ
  time, both measured here.
- lock loss: a halved laser signal and a resonance jump.
- Q estimators: the dither's phase slope against the amplitude over the static compliance,
  on a nominal plant, a miscalibrated laser and a stiffer spring than the model's.
- trade-off: Allan deviation and ramp lag against the loop bandwidth (track-tradeoff.png).
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from benchmarks._plant_truth import NaturalFrequencyRecord
from labrig.bench.config import BenchConfig, load_bench, shipped_config
from labrig.bench.instruments import Bench, open_bench
from labrig.benchmarking import BenchResult, output_path, quick, record_details
from labrig.drivers.keyence import LaserAnalog
from labrig.drivers.sim.daq import SimDaq
from labrig.drivers.sim.plant import Plant
from labrig.measure.measurement import run_sweep
from labrig.measure.programme import parse_ramp, steps
from labrig.measure.sweep import SweepSettings
from labrig.measure.track_run import TrackOutcome, run_track
from labrig.measure.tracking import TrackSettings
from labrig.models import FullModel, small_signal
from labrig.models.creep import resonance_after
from labrig.replay import replay_track
from labrig.reports.tracking import (
    SweepMark,
    characterise,
    creep_figure,
    fig3,
    write_tradeoff_chart,
)
from labrig.session.store import open_session

SUMMARY = """Resonance tracking on the virtual bench against the plant's truth: lock, error
and replay of a 1–4 kV ramp, the ramp against adaptive sweeps, the creep after a DC step,
a Fig. 3 map by tracking against 21 adaptive sweeps, lock-loss detection, two Q estimators
and the loop bandwidth's trade-off; and an adaptive sweep's f_r against the truth at its
stated time."""
AC_V = 150.0


def _config() -> BenchConfig:
    return load_bench(shipped_config("sim.toml"))


def _track(settings: TrackSettings, path: Path, faults=(), bench: Bench | None = None):
    bench = bench or open_bench(_config(), faults=faults)
    try:
        return run_track(bench, settings, path)
    finally:
        bench.close()


def _sweep(dc_V: float, path: Path, resolution_hz: float = 0.05):
    """An adaptive sweep on a fresh bench, its fit's stated time and the plant's truth then.

    The truth is what the fit reports: the natural frequency of small vibrations under the
    drive, with the film's creep (`Plant.natural_frequency_Hz`, recorded after every
    block), at the fit's reference time (the middle of the sweep's span: the fit models
    the creep's drift during the sweep)."""
    bench = open_bench(_config())
    assert bench.plant is not None
    truth = NaturalFrequencyRecord(bench.plant, dc_V, AC_V)

    try:
        settings = SweepSettings(dc_V=dc_V, ac_V=AC_V, start_hz=1.0, stop_hz=500.0,
                                 mode="adaptive", resolution_hz=resolution_hz)
        outcome = run_sweep(bench, settings, path, block_sinks=[truth])
    finally:
        bench.close()
    fit = outcome.fit
    assert fit is not None and fit.reference_time_s is not None
    t = fit.reference_time_s
    return outcome, truth.at(t), t


def _at_drive(fit) -> float:
    """The sweep's resonance at its largest vibration amplitude (the phase resonance a
    tracking loop locks on at the same drive), from the fit's own hardening term:
    F(a_max) = F(0)·√(1 + γ)."""
    return fit.resonance_Hz * math.sqrt(1.0 + fit.term_values.get("hardening", 0.0))


def _crossing(outcome: TrackOutcome, dc_V: float) -> tuple[float, float, float, int]:
    """(tracked, true, model) f_r where the locked rows cross dc_V, and the row index."""
    rows = outcome.rows
    idx = np.flatnonzero(rows["locked"])
    k = int(np.argmin(np.abs(rows["dc_V"][idx] - dc_V)))
    i = idx[k]
    j = idx[min(k + 1, idx.size - 1)] if rows["dc_V"][i] < dc_V else idx[max(k - 1, 0)]
    span = rows["dc_V"][j] - rows["dc_V"][i]
    w = (dc_V - rows["dc_V"][i]) / span if span != 0 else 0.0
    w = min(max(w, 0.0), 1.0)  # the ramp's end: the last locked row

    def mix(a: np.ndarray) -> float:
        return float((1 - w) * a[i] + w * a[j])
    assert outcome.truth_Hz is not None
    return mix(rows["freq_Hz"]), mix(outcome.truth_Hz), mix(rows["model_freq_Hz"]), int(i)


@quick
def bench_track_one_sweep() -> list[BenchResult]:
    """One adaptive sweep at 2150 V (0.05 Hz resolution): its f_r against the truth at its
    stated time; the cheapest figure that showed the regression of decision 0030."""
    with tempfile.TemporaryDirectory() as tmp:
        outcome, truth, t = _sweep(2150.0, Path(tmp) / "sweep.h5")
    fit = outcome.fit
    assert fit is not None
    err = fit.resonance_Hz - truth
    daq_s = outcome.result.samples / 2e4
    record_details("one_sweep", {"resonance_Hz": fit.resonance_Hz,
                        "resonance_stderr_Hz": fit.resonance_stderr_Hz, "true_Hz": truth,
                        "stated_time_s": t, "drift_Hz_per_s": fit.drift_Hz_per_s,
                        "terms": list(fit.terms), "status": fit.status, "daq_s": daq_s})
    return [
        BenchResult("adaptive sweep at 2150 V: f_r − truth at its stated time", err, "Hz",
                    "|·| <= 0.05 Hz", abs(err) <= 0.05),
        BenchResult("adaptive sweep at 2150 V: its stated time", t, "s", "reference"),
        BenchResult("adaptive sweep at 2150 V: DAQ time", daq_s, "s", "reference"),
    ]


@quick
def bench_track_short_ramp() -> list[BenchResult]:
    """A short ramp (1000 → 2500 V at 20 V/s, 150 V AC, 1 Hz loop): the lock and the error
    against the truth, the figures of the long ramp at a tenth of its cost."""
    with tempfile.TemporaryDirectory() as tmp:
        settings = TrackSettings(ac_V=AC_V, programme=parse_ramp("1000:2500@20"),
                                 bandwidth_Hz=1.0)
        outcome = _track(settings, Path(tmp) / "short.h5")
    summary = outcome.summary()
    record_details("short_ramp", {"summary": summary})
    rms = summary["tracking_error_rms_Hz"]
    return [
        BenchResult("short ramp 1000:2500@20: locked", summary["lock_fraction"] * 100, "%",
                    ">= 95 %", summary["lock_fraction"] >= 0.95),
        BenchResult("short ramp: tracked − true f_r(t), rms", rms, "Hz", "<= 0.1 Hz", rms <= 0.1),
    ]


def bench_track_ramp() -> list[BenchResult]:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "ramp.h5"
        settings = TrackSettings(ac_V=AC_V, programme=parse_ramp("1000:4000@20"), bandwidth_Hz=1.0)
        outcome = _track(settings, path)
        session = open_session(path)
        replayed = replay_track(session)
        exact = len(replayed) == len(session.track) and all(
            np.array_equal(np.array([getattr(r, n) for r in replayed]), session.track[n],
                           equal_nan=True)
            for n in session.track.dtype.names
        )
        model = FullModel(_config().actuator)
        marks, diffs, table = [], [], []
        for v in (1150.0, 2150.0, 3150.0):
            tracked, true, hist, _ = _crossing(outcome, v)
            sweep, sweep_truth, t_sweep = _sweep(v, Path(tmp) / f"sweep-{v:g}.h5")
            fit = sweep.fit
            assert fit is not None
            fresh = small_signal(model, v).frequency_hz
            track_fresh = tracked - (hist - fresh)  # the model's creep along the ramp removed
            crept = resonance_after(model, v, t_sweep).frequency_hz
            sweep_fresh = _at_drive(fit) - (crept - fresh)  # and at the sweep's stated time
            diffs.append(track_fresh - sweep_fresh)
            marks.append(SweepMark(v, fit.resonance_Hz, fit.resonance_stderr_Hz,
                                   fit.stiffness_N_per_m, corrected_Hz=sweep_fresh + hist - fresh))
            table.append({"dc_V": v, "tracked_Hz": tracked, "tracked_true_Hz": true,
                          "tracked_creep_corrected_Hz": track_fresh,
                          "sweep_Hz": fit.resonance_Hz, "sweep_stderr_Hz": fit.resonance_stderr_Hz,
                          "sweep_true_Hz": sweep_truth, "sweep_at_drive_Hz": _at_drive(fit),
                          "sweep_creep_corrected_Hz": sweep_fresh,
                          "sweep_stated_time_s": t_sweep,
                          "difference_Hz": track_fresh - sweep_fresh,
                          "sweep_daq_s": sweep.result.samples / 2e4})
        fig3(outcome.rows, output_path("track-fig3.png"),
             "Fig. 3 from one tracking run: 1000 → 4000 V at 20 V/s, 150 V AC",
             marks, outcome.truth_Hz, _config().actuator.end_mass_kg)
        summary = outcome.summary()
        rows = outcome.rows
        locked = rows["locked"]
        q_err = rows["q"][locked] - 10.0
        qc_err = rows["q_compliance"][locked] - 10.0
        record_details("ramp", {"summary": summary, "replay_exact": exact, "versus_sweeps": table,
                       "q_dither_bias": float(np.mean(q_err)), "q_dither_sd": float(np.std(q_err)),
                       "q_compliance_bias": float(np.mean(qc_err)),
                       "q_compliance_sd": float(np.std(qc_err))})
    rms = summary["tracking_error_rms_Hz"]
    return [
        BenchResult("ramp 1000:4000@20, 150 V AC, 1 Hz: locked", summary["lock_fraction"] * 100,
                    "%", ">= 95 %", summary["lock_fraction"] >= 0.95),
        BenchResult("ramp: tracked − true f_r(t), rms", rms, "Hz", "<= 0.1 Hz", rms <= 0.1),
        BenchResult("ramp: replay reproduces /track", float(exact), "bool", "exactly", exact),
        *[BenchResult(f"ramp vs adaptive sweep at {t['dc_V']:g} V (creep-corrected)",
                      t["difference_Hz"], "Hz", "|·| <= 0.1 Hz", abs(t["difference_Hz"]) <= 0.1)
          for t in table],
    ]


def bench_track_creep_step() -> list[BenchResult]:
    with tempfile.TemporaryDirectory() as tmp:
        settings = TrackSettings(ac_V=AC_V, programme=steps([1000.0, 3000.0], 120.0, 2000.0),
                                 bandwidth_Hz=1.0)
        outcome = _track(settings, Path(tmp) / "creep.h5")
    rows, truth = outcome.rows, outcome.truth_Hz
    assert truth is not None
    at_3000 = rows["locked"] & (rows["dc_V"] > 2999.0)
    step_end = float(rows["time_s"][at_3000][0])
    settled = at_3000 & (rows["time_s"] >= step_end + 2.0)  # 2 s: > 10 loop time constants
    err = rows["freq_Hz"][settled] - truth[settled]
    creep = float(truth[settled][-1] - truth[settled][0])
    creep_figure(outcome, output_path("track-creep.png"),
                 "DC step 1000 → 3000 V held 120 s (150 V AC, 1 Hz loop): creep as it happens")
    record_details("creep", {"max_abs_error_Hz": float(np.max(np.abs(err))),
                    "rms_error_Hz": float(np.sqrt(np.mean(err**2))), "creep_Hz": creep,
                    "model_minus_truth_end_Hz": float(rows["model_freq_Hz"][-1] - truth[-1]),
                    "summary": outcome.summary()})
    worst = float(np.max(np.abs(err)))
    return [
        BenchResult("creep step 1000→3000 V, 120 s: max |tracked − true| once settled", worst,
                    "Hz", "<= 0.05 Hz", worst <= 0.05),
        BenchResult("creep step: the plant's creep over the hold", creep, "Hz", "reference"),
    ]


def bench_track_map_speed() -> list[BenchResult]:
    volts = [1000.0 + 150.0 * k for k in range(21)]
    with tempfile.TemporaryDirectory() as tmp:
        settings = TrackSettings(ac_V=AC_V, programme=parse_ramp("1000:4000@100"),
                                 bandwidth_Hz=1.0)
        outcome = _track(settings, Path(tmp) / "map.h5")
        crossings = [_crossing(outcome, v) for v in volts]
        track_errors = [abs(c[0] - c[1]) for c in crossings]
        sweep_time, sweep_errors = 0.0, []
        for v in volts:
            sweep, truth, _ = _sweep(v, Path(tmp) / f"s{v:g}.h5", resolution_hz=0.1)
            sweep_time += sweep.result.samples / 2e4
            assert sweep.fit is not None
            sweep_errors.append(abs(sweep.fit.resonance_Hz - truth))
    ratio = outcome.duration_s / sweep_time
    record_details("map", {"voltages": volts, "tracking_daq_s": outcome.duration_s,
                  "sweeps_daq_s": sweep_time, "ratio": ratio,
                  "tracking_max_error_Hz": max(track_errors),
                  "sweeps_max_error_Hz": max(sweep_errors)})
    return [
        BenchResult("map of 21 voltages 1–4 kV: tracking (ramp at 100 V/s) DAQ time",
                    outcome.duration_s, "s", "reference"),
        BenchResult("map: 21 adaptive sweeps (1–500 Hz, 0.1 Hz) DAQ time", sweep_time, "s",
                    "reference"),
        BenchResult("map: tracking / sweeps measurement time", ratio, "ratio", "<= 0.1",
                    ratio <= 0.1),
        BenchResult("map: tracking, worst |f_r − true| of the 21", max(track_errors), "Hz",
                    "<= 0.1 Hz", max(track_errors) <= 0.1),
        BenchResult("map: sweeps, worst |f_r − true| of the 21 at their stated times",
                    max(sweep_errors), "Hz", "<= 0.1 Hz", max(sweep_errors) <= 0.1),
    ]


def bench_track_lock_loss() -> list[BenchResult]:
    out, saved = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        for fault, answer in (("laser-dim", "reacquire"), ("resonance-jump", "hold"),
                              ("resonance-jump", "stop")):
            at_s = 8.0
            settings = TrackSettings(ac_V=AC_V, programme=steps([2000.0], 10.0, 2000.0),
                                     on_lock_loss=answer, hold_timeout_s=2.0)
            o = _track(settings, Path(tmp) / f"{fault}-{answer}.h5", faults=((fault, at_s),))
            unlock = next(e for e in o.events if e.kind == "unlock")
            delay = unlock.time_s - at_s
            saved[f"{fault}/{answer}"] = {"detected_after_s": delay, "event": unlock.message,
                                          "exit_status": o.result.exit_status,
                                          "events": [e.__dict__ for e in o.events]}
            out.append(BenchResult(f"lock loss: {fault} detected ({answer})", delay, "s",
                                   "<= 1 s", 0 <= delay <= 1.0))
    record_details("lock_loss", saved)
    return out


def bench_track_q_estimators() -> list[BenchResult]:
    """Q by the dither's phase slope and by the amplitude over the static compliance, on the
    nominal virtual bench and two wrong-model benches (the true Q is 1/(2·0.05) = 10)."""
    base = _config()
    assert base.plant is not None
    cases = {
        "nominal": (base.plant, base.actuator),
        "laser reads 5 % high": (replace(base.plant, laser=LaserAnalog(
            mm_per_V=base.laser.mm_per_V / 1.05, offset_V=base.laser.offset_V,
            out_of_range_V=base.laser.out_of_range_V, alarm_V=base.laser.alarm_V)),
            base.actuator),
        "spring 10 % stiffer than the model": (base.plant, replace(
            base.actuator, spring_stiffness_N_per_m=base.actuator.spring_stiffness_N_per_m * 1.1)),
    }
    out, saved = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, (plant_cfg, plant_params) in cases.items():
            plant = Plant(plant_cfg, plant_params, base.daq.sample_rate_Hz)
            bench = Bench(base, SimDaq(plant), plant)
            bench.daq.configure(base.daq)
            settings = TrackSettings(ac_V=AC_V, programme=steps([2000.0], 8.0, 2000.0))
            o = _track(settings, Path(tmp) / f"{len(saved)}.h5", bench=bench)
            sel = o.rows["locked"] & (o.rows["time_s"] > o.rows["time_s"][0] + 3.0)
            qd, qc = o.rows["q"][sel], o.rows["q_compliance"][sel]
            saved[name] = {"q_dither": float(np.mean(qd)), "q_dither_sd": float(np.std(qd)),
                           "q_compliance": float(np.mean(qc)),
                           "q_compliance_sd": float(np.std(qc))}
            out.append(BenchResult(f"Q, {name}: dither phase slope", float(np.mean(qd)), "",
                                   "true 10"))
            out.append(BenchResult(f"Q, {name}: amplitude / compliance", float(np.mean(qc)),
                                   "", "true 10"))
    record_details("q_estimators", saved)
    return out


def bench_track_tradeoff() -> list[BenchResult]:
    results = characterise(_config(), (0.1, 0.3, 1.0, 2.0, 4.0), ac_V=AC_V)
    write_tradeoff_chart(results, output_path("track-tradeoff.png"))
    record_details("tradeoff", [r.as_dict() for r in results])
    out = []
    for r in results:
        out.append(BenchResult(f"loop {r.bandwidth_Hz:g} Hz: Allan deviation at 1 s",
                               r.adev_at(1.0) * 1e3, "mHz", "reference"))
        out.append(BenchResult(f"loop {r.bandwidth_Hz:g} Hz: ramp lag (1/(2πB) = "
                               f"{r.expected_lag_s:.3f} s)", r.lag_s, "s", "reference"))
    return out

