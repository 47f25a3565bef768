"""The virtual bench's plant: integrator accuracy, resonances, amplifier, laser, faults."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from labrig.drivers.keyence import ALARM, OUT_OF_RANGE, LaserAnalog
from labrig.drivers.sim.faults import parse_fault
from labrig.drivers.sim.plant import Plant, PlantConfig, actuator_capacitance_F
from labrig.drivers.trek import TrekAmplifier, TrekSpec
from labrig.models import FullModel, equilibrium, load_actuator, published_cubic, small_signal

PARAMS = load_actuator()
FULL = FullModel(PARAMS)
FS = 10_000.0
QUIET = PlantConfig(
    laser_noise_m=0.0, monitor_noise_V=0.0, ai_quantum_V=0.0, amplifier_bandwidth=False
)


def lock_in(x: np.ndarray, freq_hz: float, fs: float = FS) -> complex:
    """Complex amplitude of the line at freq_hz: least squares on 1, t, cos, sin."""
    t = np.arange(x.size) / fs
    w = 2 * math.pi * freq_hz * t
    basis = np.vstack([np.ones_like(t), t, np.cos(w), np.sin(w)]).T
    c = np.linalg.lstsq(basis, x, rcond=None)[0]
    return complex(c[2], -c[3])


def peak_of_second_order(freqs_hz: np.ndarray, magnitude: np.ndarray, f_ref: float) -> float:
    """Peak of |H| from 1/|H|² = a + b x + c x², x = (f/f_ref)², exact for a 2nd-order system."""
    x = (freqs_hz / f_ref) ** 2
    basis = np.vstack([np.ones_like(x), x, x * x]).T
    _, b, c = np.linalg.lstsq(basis, magnitude**-2, rcond=None)[0]
    return f_ref * math.sqrt(-b / (2 * c))


class Bench:
    """A plant brought to a DC bias with a slow ramp, then driven with phase-continuous sines."""

    def __init__(self, config: PlantConfig, dc_V: float, fs: float = FS) -> None:
        self.plant = Plant(config, PARAMS, fs)
        self.fs = fs
        self.dc_V = dc_V
        self.gain = config.amplifier.spec.gain_V_per_V
        self._phase = 0.0
        t = np.arange(round(0.3 * fs)) / fs
        self.plant.process(dc_V * np.minimum(t / 0.2, 1.0) / self.gain)

    def drive(self, freq_hz: float, ac_V: float, seconds: float) -> np.ndarray:
        n = round(seconds * self.fs)
        phase = self._phase + 2 * math.pi * freq_hz * np.arange(1, n + 1) / self.fs
        self._phase = float(phase[-1])
        return self.plant.process((self.dc_V + ac_V * np.sin(phase)) / self.gain)


def laser_m(config: PlantConfig, out: np.ndarray) -> np.ndarray:
    disp, valid = config.laser.to_displacement_m(out[0])
    assert valid.all()
    return disp


# -- physics ---------------------------------------------------------------------------------
def test_capacitance_follows_the_stretched_film() -> None:
    p = PARAMS
    by_hand = 3.98e-11 * 2 * 0.014 * p.L2_m * (3.0 * 5.0) ** 2 / 0.001
    assert actuator_capacitance_F(p, 3.0) == pytest.approx(by_hand)
    assert actuator_capacitance_F(p, 3.6) / actuator_capacitance_F(p, 3.0) == pytest.approx(1.44)
    plant = Plant(replace(QUIET, parasitic_capacitance_F=200e-12), p, FS)
    assert plant.capacitance_F(3.0) == pytest.approx(by_hand + 200e-12)


def test_rest_state_reads_zero() -> None:
    plant = Plant(QUIET, PARAMS, FS)
    out = plant.process(np.zeros(500))
    np.testing.assert_allclose(out, 0.0, atol=1e-12)
    assert plant.time_s == pytest.approx(0.05)
    assert plant.state.stretch == pytest.approx(equilibrium(FULL, 0.0).stretch)


def test_integrator_matches_a_tight_reference_solution() -> None:
    cfg = replace(QUIET, damping_ratio=0.02, damping_reference_dc_V=2150.0)
    plant = Plant(cfg, PARAMS, FS)
    t = np.arange(round(0.4 * FS)) / FS
    hv = 2150 * np.minimum(t / 0.1, 1.0) + 100 * np.sin(2 * math.pi * 240 * t) * (t > 0.1)
    out = np.concatenate([plant.process(hv[i : i + 700] / 2000) for i in range(0, t.size, 700)], 1)
    lam = plant.zero_stretch + laser_m(cfg, out) / PARAMS.L1_m
    omega = 2 * math.pi * small_signal(FULL, 2150.0).frequency_hz

    def rhs(ti: float, y: np.ndarray) -> list[float]:
        phi = np.interp(ti, t, hv)
        return [
            y[1],
            -FULL.accel(y[0], phi, y[2]) - 0.04 * omega * y[1],
            FULL.dashpot_rate(y[0], y[2]),
        ]

    ref = solve_ivp(
        rhs, (0, t[-1]), [plant.zero_stretch, 0.0, 3.0], t_eval=t, method="DOP853",
        rtol=1e-11, atol=1e-13, max_step=1 / FS,
    )  # fmt: skip
    amplitude = np.ptp(lam[-1000:]) / 2
    assert amplitude > 0.05  # a large, nonlinear vibration
    assert np.max(np.abs(lam - ref.y[0])) < 2e-4 * amplitude
    assert plant.state.zeta - 3.0 == pytest.approx(ref.y[2][-1] - 3.0, rel=1e-3)


def test_output_does_not_depend_on_how_the_input_is_split() -> None:
    cfg = replace(QUIET, damping_reference_dc_V=2150.0)
    t = np.arange(3000) / FS
    ao = (2000 * np.minimum(t / 0.1, 1) + 80 * np.sin(2 * math.pi * 230 * t)) / 2000
    whole = Plant(cfg, PARAMS, FS).process(ao)
    plant = Plant(cfg, PARAMS, FS)
    pieces = np.concatenate([plant.process(ao[i : i + 137]) for i in range(0, ao.size, 137)], 1)
    # Equal up to the first-order hold's error on the (split-dependent) remainder.
    for got, want in zip(pieces, whole, strict=True):
        assert np.max(np.abs(got - want)) < 2e-4 * np.ptp(want)


def test_resonance_is_the_small_signal_frequency_with_damping() -> None:
    zeta_d, dc = 0.02, 2150.0
    cfg = replace(PlantConfig(damping_ratio=zeta_d), dashpot_creep=False)
    bench = Bench(cfg, dc)
    f_n = small_signal(FULL, dc).frequency_hz
    freqs = f_n + np.arange(-3.0, 3.01, 0.5)
    gains = []
    for f in freqs:
        out = bench.drive(f, 5.0, 0.5)[:, -2000:]  # 0.3 s settling = 9 time constants
        disp = laser_m(cfg, out)
        hv = cfg.amplifier.hv_from_monitor(out[1])
        gains.append(abs(lock_in(disp, f) / lock_in(hv, f)))
    peak = peak_of_second_order(freqs, np.array(gains), f_n)
    expected = f_n * math.sqrt(1 - 2 * zeta_d**2)  # displacement peak of a damped oscillator
    assert abs(peak - expected) < 0.5, (peak, expected)


def test_super_harmonic_response_at_half_the_resonance() -> None:
    """Φ² forcing: driving at f_n/2 excites the resonance at 2f."""
    zeta_d, dc = 0.01, 2150.0
    cfg = replace(PlantConfig(damping_ratio=zeta_d), dashpot_creep=False)
    f_n = small_signal(FULL, dc).frequency_hz
    bench = Bench(cfg, dc)
    drive = f_n / 2 + np.arange(-0.75, 0.76, 0.1875)
    lines = []
    for f in drive:
        out = bench.drive(f, 100.0, 0.8)[:, -2000:]  # 0.6 s settling = 9 time constants
        lines.append(abs(lock_in(laser_m(cfg, out), 2 * f)))
    response_peak = 2 * peak_of_second_order(drive, np.array(lines), f_n / 2)
    assert abs(response_peak - f_n * math.sqrt(1 - 2 * zeta_d**2)) < 0.5
    off = Bench(cfg, dc).drive(0.4 * f_n, 100.0, 0.5)[:, -2000:]
    off_line = abs(lock_in(laser_m(cfg, off), 0.8 * f_n))
    assert max(lines) > 8 * off_line  # resonant gain 1/(2ζ) = 50 vs 1/(1 - 0.64) = 2.8


def test_sub_harmonic_response_at_twice_the_resonance() -> None:
    """Parametric excitation: above threshold, driving at 2 f_n grows a line at f/2."""
    dc = 5000.0
    cfg = replace(
        PlantConfig(damping_ratio=0.001, amplifier=TrekAmplifier(TrekSpec.preset("20/20C-HS"))),
        dashpot_creep=False,
    )
    f_n = small_signal(FULL, dc).frequency_hz

    def half_line(freq_hz: float, ac_V: float) -> tuple[float, float, float]:
        disp = laser_m(cfg, Bench(cfg, dc).drive(freq_hz, ac_V, 2.0))
        early, late = disp[:1000], disp[-2000:]
        half = freq_hz / 2
        return abs(lock_in(early, half)), abs(lock_in(late, half)), abs(lock_in(late, freq_hz))

    early, late, drive_line = half_line(2 * f_n, 200.0)  # above the threshold
    assert late > 10 * early  # it grows from the start-up transient
    assert late > 20 * drive_line  # and dominates the response at the drive frequency
    early, late, _ = half_line(2 * f_n, 25.0)  # below the threshold (h < 4 ζ_d)
    assert late < 0.5 * early  # the transient decays
    early, late, drive_line = half_line(2.4 * f_n, 200.0)  # outside the instability tongue
    assert late < 0.05 * drive_line


def test_current_monitor_reads_the_capacitive_current() -> None:
    dc, ac, f = 2150.0, 100.0, 150.0
    cfg = replace(QUIET, dashpot_creep=False)
    bench = Bench(cfg, dc)
    out = bench.drive(f, ac, 0.4)[:, -2000:]
    current = cfg.amplifier.current_from_monitor(out[2])
    hv = cfg.amplifier.hv_from_monitor(out[1])
    stretch = bench.plant.zero_stretch + laser_m(cfg, out) / PARAMS.L1_m
    cap = bench.plant.capacitance_F(stretch)
    # I = d(C·V)/dt over each sample interval, C from the measured stretch.
    expected = np.diff(cap * hv) * FS
    np.testing.assert_allclose(current[1:], expected, rtol=1e-6, atol=1e-9)
    # V dC/dt adds about 16 % to C dV/dt here (the stretch swings in phase with the voltage).
    c_dv = 2 * math.pi * f * bench.plant.capacitance_F(equilibrium(FULL, dc).stretch) * ac
    assert abs(lock_in(current, f)) == pytest.approx(1.16 * c_dv, rel=0.03)


def test_current_limit_slows_a_step() -> None:
    amp = TrekAmplifier(TrekSpec.preset("20/20C"), current_monitor_A_per_V=5e-3)
    cfg = replace(QUIET, amplifier=amp)
    plant = Plant(cfg, PARAMS, FS)
    out = plant.process(np.full(200, 1.0))  # a 2 kV step
    hv = amp.hv_from_monitor(out[1])
    cap = plant.capacitance_F(plant.zero_stretch)
    assert hv[0] == pytest.approx(20e-3 / cap / FS, rel=0.02)  # one current-limited step
    assert hv[-1] == pytest.approx(2000.0)
    current = amp.current_from_monitor(out[2])
    assert np.max(current) == pytest.approx(20e-3, rel=0.03)


#: TREK 20/20C large-signal bandwidth from the Advanced Energy/TREK datasheet (2022):
#: "DC to > 7.5 kHz (−3 dB)". Written here as a number, not read from `TrekSpec`, so the
#: plant is held to the datasheet, not to itself.
DATASHEET_BANDWIDTH_HZ = 7.5e3


def test_amplifier_bandwidth_is_the_datasheet_figure() -> None:
    """Guards: the plant's amplifier low-pass sits at the datasheet's −3 dB frequency.

    A small sine (20 V, far from the slew and current limits) at 7.5 kHz, 1 MS/s: the
    output is 1/√2 of gain × input and lags by 45° (a one-pole low-pass at its corner); at
    a tenth of the frequency it is 1/√1.01. Oracle: the datasheet figure above and the
    one-pole response |H| = 1/√(1 + (f/f_c)²), phase −atan(f/f_c); a bandwidth 15 % off
    reads 0.65 or 0.75 at 7.5 kHz."""
    fs = 1e6
    plant = Plant(replace(QUIET, amplifier_bandwidth=True), PARAMS, fs)
    gain = plant.config.amplifier.spec.gain_V_per_V
    for f, expected in ((DATASHEET_BANDWIDTH_HZ, 1 / math.sqrt(2)), (750.0, 1 / math.sqrt(1.01))):
        t = (plant.samples_processed + np.arange(round(40 * fs / f))) / fs
        ao = 0.01 * np.sin(2 * math.pi * f * t)
        hv = plant.config.amplifier.hv_from_monitor(plant.process(ao)[1])
        keep = slice(round(20 * fs / f), None)  # 20 periods on: the filter's transient is gone
        h = lock_in(hv[keep], f, fs) / lock_in(gain * ao[keep], f, fs)
        assert abs(h) == pytest.approx(expected, rel=0.01)
        # the sampled filter leads the analog one by half a sample (0.024 rad at 7.5 kHz)
        lag = -math.atan(f / DATASHEET_BANDWIDTH_HZ)
        assert np.angle(h) == pytest.approx(lag, abs=0.5 * 2 * math.pi * f / fs + 0.003)


def test_dashpot_creeps_towards_the_stretch() -> None:
    bench = Bench(QUIET, 3000.0)
    before = bench.plant.state
    bench.drive(100.0, 0.0, 1.0)
    after = bench.plant.state
    rate = FULL.dashpot_rate(after.stretch, 0.5 * (before.zeta + after.zeta))
    assert after.zeta - before.zeta == pytest.approx(rate * 1.0, rel=0.02)
    assert after.zeta > before.zeta  # creeping towards the stretch
    frozen = Bench(replace(QUIET, dashpot_creep=False), 3000.0)
    frozen.drive(100.0, 0.0, 1.0)
    assert frozen.plant.state.zeta == FULL.zeta_default


def test_any_model_can_be_injected() -> None:
    cubic = published_cubic(PARAMS)
    plant = Plant(QUIET, PARAMS, FS, model=cubic)
    t = np.arange(6000) / FS
    plant.process(2150 * np.minimum(t / 0.2, 1) / 2000)
    assert plant.state.stretch == pytest.approx(equilibrium(cubic, 2150.0).stretch, abs=2e-3)


def test_reset_and_seed_make_runs_repeatable() -> None:
    plant = Plant(PlantConfig(seed=7), PARAMS, FS)
    ao = np.linspace(0, 1, 800)
    first = plant.process(ao)
    plant.inject("interlock-open", 0.01)
    plant.reset()
    assert plant.time_s == 0 and not plant.faults
    np.testing.assert_array_equal(plant.process(ao), first)
    assert not np.array_equal(Plant(PlantConfig(seed=8), PARAMS, FS).process(ao), first)


def test_noise_and_quantisation() -> None:
    # (dashpot frozen: at rest the relaxed-at-pre-stretch dashpot creeps by a few µm/s)
    cfg = PlantConfig(
        laser_noise_m=2e-6, monitor_noise_V=1e-3, ai_quantum_V=0.0, dashpot_creep=False
    )
    out = Plant(cfg, PARAMS, FS).process(np.zeros(5000))
    assert np.std(out[0]) * cfg.laser.m_per_V == pytest.approx(2e-6, rel=0.1)
    assert np.std(out[1]) == pytest.approx(1e-3, rel=0.1)
    quantised = PlantConfig(laser_noise_m=5e-6, laser_quantum_V=1e-3)
    out = Plant(quantised, PARAMS, FS).process(np.zeros(5000))
    np.testing.assert_allclose(out / quantised.ai_quantum_V, np.round(out / quantised.ai_quantum_V))
    q = quantised.ai_quantum_V
    np.testing.assert_allclose(out[0], np.round(out[0] / 1e-3) * 1e-3, atol=q / 2 + 1e-12)


# -- faults ---------------------------------------------------------------------------------
def test_interlock_open_drives_zero() -> None:
    plant = Plant(QUIET, PARAMS, FS)
    plant.inject("interlock-open", at_s=0.05)
    out = plant.process(np.full(1500, 0.5))
    hv = QUIET.amplifier.hv_from_monitor(out[1])
    assert hv[400] == pytest.approx(1000.0)
    assert np.all(hv[600:] == 0.0)
    # It falls at the current limit, not in one sample.
    assert 0 < hv[500] < 1000.0


def test_breakdown_spike() -> None:
    plant = Plant(QUIET, PARAMS, FS)
    plant.inject("overcurrent", at_s=0.1)
    out = plant.process(np.full(2000, 0.5))
    current = QUIET.amplifier.current_from_monitor(out[2])
    hv = QUIET.amplifier.hv_from_monitor(out[1])
    window = slice(1000, 1010)  # 1 ms at 10 kS/s
    np.testing.assert_allclose(current[window], 20e-3)
    assert np.all(hv[window] == 0.0)
    assert abs(current[900]) < 1e-6 and hv[1500] == pytest.approx(1000.0)


def test_laser_alarm_level_and_hold() -> None:
    laser = LaserAnalog()
    level = Plant(QUIET, PARAMS, FS)
    level.inject("laser-alarm", at_s=0.02, duration_s=0.01)
    out = level.process(np.linspace(0, 0.5, 500))
    assert np.all(out[0, 200:300] == 10.8)
    disp, valid = laser.to_displacement_m(out[0])
    assert not valid[200:300].any() and np.isnan(disp[200:300]).all()
    assert valid[:200].all() and valid[300:].all()
    assert (laser.classify(out[0])[200:300] == ALARM).all()

    hold = Plant(replace(QUIET, laser_alarm_mode="hold"), PARAMS, FS)
    hold.inject("laser-alarm", at_s=0.02, duration_s=0.01)
    out = hold.process(np.linspace(0, 0.5, 500))
    assert np.all(out[0, 200:300] == out[0, 199])
    assert out[0, 300] != out[0, 199]


def test_laser_out_of_range_and_monitor_offset() -> None:
    plant = Plant(QUIET, PARAMS, FS)
    plant.inject("laser-out-of-range", at_s=0.01)
    plant.inject("monitor-offset", at_s=0.01)
    out = plant.process(np.full(200, 0.2))
    assert np.all(out[0, 100:] == 10.0)
    assert (LaserAnalog().classify(out[0, 100:]) == OUT_OF_RANGE).all()
    assert out[1, 150] - out[1, 50] == pytest.approx(0.5)


def test_daq_faults_are_handed_to_the_backend() -> None:
    plant = Plant(QUIET, PARAMS, FS)
    plant.inject("buffer-overrun", at_s=0.5)
    plant.inject("device-missing", at_s=1.0)
    assert plant.pending_daq_fault(0.4) is None
    assert plant.pending_daq_fault(0.6) == "buffer-overrun"
    assert plant.pending_daq_fault(0.7) is None  # one shot
    assert plant.pending_daq_fault(1.5) == "device-missing"
    assert plant.pending_daq_fault(2.5) == "device-missing"  # persists
    with pytest.raises(ValueError, match=r"unknown fault 'smoke'.*laser-alarm"):
        plant.inject("smoke", 0.0)
    assert parse_fault("interlock-open@1.5") == ("interlock-open", 1.5)
    with pytest.raises(ValueError, match="seconds"):
        parse_fault("interlock-open@soon")


def test_bad_input_is_refused() -> None:
    plant = Plant(QUIET, PARAMS, FS)
    with pytest.raises(ValueError, match="1-D"):
        plant.process(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="NaN"):
        plant.process(np.array([0.0, np.nan]))
    with pytest.raises(ValueError, match="underdamped"):
        PlantConfig(damping_ratio=1.0)


# -- truth: the resonance the plant knows at every instant ---------------------------------
def _phase_at(bench: Bench, freq_hz: float, ac_V: float) -> float:
    """Displacement phase relative to the HV monitor, after the transient has died out."""
    bench.drive(freq_hz, ac_V, 0.5)  # ring-down: τ = Q/(πf) = 13 ms at Q = 10
    out = bench.drive(freq_hz, ac_V, 1.0)
    return float(np.angle(lock_in(out[0], freq_hz) / lock_in(out[1], freq_hz)))


@pytest.mark.parametrize("ac_V", [30.0, 150.0])
def test_the_phase_truth_is_where_the_simulated_response_is_in_quadrature(ac_V) -> None:
    """Oracle: the plant's own time-stepped response (not the harmonic balance the truth
    uses): driven at the truth's frequency the displacement lags the HV by 90°."""
    cfg = replace(QUIET, dashpot_creep=False)
    bench = Bench(cfg, 3150.0)
    truth = bench.plant.true_resonance_Hz(bench.plant.time_s, 3150.0, ac_V)
    small = bench.plant.true_resonance_Hz(bench.plant.time_s, 3150.0, ac_V, "small-signal")
    phase = _phase_at(bench, truth, ac_V)
    # 1 mrad of phase is 1e-3·f/(2Q) = 12 mHz at Q = 10
    assert phase == pytest.approx(-math.pi / 2, abs=2e-3)
    if ac_V == 150.0:  # the drive hardens the actuator: the quadrature moves up
        assert 0.05 < truth - small < 0.15
        assert _phase_at(bench, small, ac_V) > -math.pi / 2 + 0.005


def test_the_truth_follows_the_creep_of_the_dashpot() -> None:
    bench = Bench(QUIET, 3000.0)
    t_early = bench.plant.time_s
    bench.drive(241.0, 0.0, 5.0)
    t_late = bench.plant.time_s
    early = bench.plant.true_resonance_Hz(t_early, 3000.0, definition="small-signal")
    late = bench.plant.true_resonance_Hz(t_late, 3000.0, definition="small-signal")
    assert bench.plant.zeta_at(t_late) > bench.plant.zeta_at(t_early)
    # the same number from the model at the logged ζ: the log is the plant's state
    zeta = float(bench.plant.zeta_at(t_late))
    assert late == pytest.approx(small_signal(FULL, 3000.0, zeta=zeta).frequency_hz, rel=1e-12)
    assert 0.1 < late - early < 0.4  # the creep stiffens the film (≈ 0.3 Hz in 5 s)
    with pytest.raises(ValueError, match="simulated"):
        bench.plant.true_resonance_Hz(t_late + 1.0, 3000.0)


def test_a_resonance_jump_steps_the_truth_and_the_response() -> None:
    cfg = replace(QUIET, dashpot_creep=False, jump_fault_Hz=8.0)
    bench = Bench(cfg, 2150.0)
    at_s = bench.plant.time_s + 0.5
    bench.plant.inject("resonance-jump", at_s)
    bench.drive(242.0, 30.0, 1.0)
    before = bench.plant.true_resonance_Hz(at_s - 0.1, 2150.0, definition="small-signal")
    after = bench.plant.true_resonance_Hz(at_s + 0.1, 2150.0, definition="small-signal")
    assert after - before == pytest.approx(8.0, abs=0.01)
    # the simulated response agrees: quadrature at the jumped truth
    truth = bench.plant.true_resonance_Hz(bench.plant.time_s, 2150.0, 30.0)
    assert _phase_at(bench, truth, 30.0) == pytest.approx(-math.pi / 2, abs=2e-3)


def test_a_dimmed_laser_halves_the_signal_not_the_physics() -> None:
    bench = Bench(replace(QUIET, dashpot_creep=False), 2150.0)
    bench.drive(230.0, 50.0, 0.5)  # past the start transient
    bright = lock_in(bench.drive(230.0, 50.0, 1.0)[0], 230.0)
    bench.plant.inject("laser-dim", bench.plant.time_s)
    dim = lock_in(bench.drive(230.0, 50.0, 1.0)[0], 230.0)
    assert abs(dim) / abs(bright) == pytest.approx(0.5, rel=1e-3)
    assert np.angle(dim / bright) == pytest.approx(0.0, abs=1e-3)


def test_a_laser_calibration_error_scales_the_reading_not_the_physics() -> None:
    """The plant's laser reads the displacement × (1 + laser_scale_error): at a DC bias,
    noise off, the reading over the exact laser's is 1.002 (the oracle: the configured
    error; the same ratio for both runs only if the film's stretch is unchanged)."""
    readings = []
    for error in (0.0, 0.002):
        bench = Bench(replace(QUIET, dashpot_creep=False, laser_scale_error=error), 2150.0)
        out = bench.drive(230.0, 0.0, 0.3)
        readings.append(float(np.mean(laser_m(bench.plant.config, out))))
    assert readings[1] / readings[0] == pytest.approx(1.002, rel=1e-6)
    with pytest.raises(ValueError, match="laser_scale_error"):
        PlantConfig(laser_scale_error=0.7)
