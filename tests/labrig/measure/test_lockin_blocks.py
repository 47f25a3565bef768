"""Lock-in: the sub-blocks behind the standard errors, the level, the refusals, and the
transfer-function helpers, against values the tests build themselves.

Oracles, none of them the lock-in's output:
- a signal made of the three components with amplitudes that *step* between sub-blocks of
  whole periods of f/2: each sub-block's fit must return that block's amplitudes exactly
  (the model is exact within a block), and the standard errors are then the standard
  errors of the mean of the known per-block amplitudes, std(ddof=1)/√blocks;
- over whole periods of f/2 every sinusoid of the model averages to zero, so the reported
  level is the record's plain mean (np.mean), for a creeping level too;
- the sampling theorem: a component at exactly the Nyquist frequency is sampled as
  a·cos(φ)·(−1)ⁿ, so its amplitude and phase cannot be told apart;
- the phase of a hand-made lag, and the ratio statistics written out by hand.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from labrig.measure.lockin import (
    Harmonics,
    LockinError,
    analyse,
    analyse_many,
    hv_lag_rad,
    transfer,
    transfer_stderr,
)

FS = 20_000.0
F = 100.0
PERIOD = round(2 * FS / F)  # samples per period of f/2: 400


def stepped(amplitudes: list[tuple[float, float, float]], per_block: int) -> np.ndarray:
    """f, 2f and f/2 with amplitudes (a1, a2, ah) held for `per_block` periods of f/2 each,
    phases 0.4, −1.0 and 2.2 at absolute time, a level of 0.05."""
    out = []
    for k, (a1, a2, ah) in enumerate(amplitudes):
        t = (k * per_block * PERIOD + np.arange(per_block * PERIOD)) / FS
        out.append(
            0.05
            + a1 * np.cos(2 * math.pi * F * t + 0.4)
            + a2 * np.cos(2 * math.pi * 2 * F * t - 1.0)
            + ah * np.cos(math.pi * F * t + 2.2)
        )
    return np.concatenate(out)


def sem(values: list[float]) -> float:
    """The standard error of the mean of per-block values."""
    return float(np.std(values, ddof=1) / math.sqrt(len(values)))


def test_each_sub_block_is_fitted_on_its_own_whole_periods() -> None:
    """Four blocks of two periods of f/2 (the default four sub-blocks): the parts are the
    blocks' own fundamentals, and the three standard errors are those of the known
    per-block amplitudes, each its own (2f and f/2 steps differ)."""
    amps = [(1.0, 0.20, 0.10), (1.1, 0.30, 0.10), (0.9, 0.25, 0.10), (1.05, 0.10, 0.10)]
    x = stepped(amps, per_block=2)
    h = analyse(x, FS, F)
    assert h.n_samples == 8 * PERIOD and h.n_blocks == 4 and h.freq_hz == F
    want = [a1 * np.exp(0.4j) for a1, _, _ in amps]
    np.testing.assert_allclose(h.fundamental_parts, want, rtol=1e-9, atol=1e-12)
    assert h.stderr == pytest.approx(sem([a[0] for a in amps]), rel=1e-8)
    assert h.stderr_second == pytest.approx(sem([a[1] for a in amps]), rel=1e-8)
    assert h.stderr_half == pytest.approx(0.0, abs=1e-10)  # the f/2 amplitude never stepped
    # the same by analyse_many, with its own default start index 0 (absolute phases)
    (many,) = analyse_many([x], FS, F)
    assert many.n_blocks == 4 and many.phase_rad == pytest.approx(
        float(np.angle(np.mean(want))), abs=1e-3
    )


@pytest.mark.parametrize("blocks", [2, 3])
def test_a_record_of_two_or_three_periods_gives_as_many_sub_blocks(blocks: int) -> None:
    """Fewer whole periods of f/2 than four: one sub-block per period, still an estimate."""
    amps = [(1.0 + 0.1 * k, 0.2, 0.1 * (k + 1)) for k in range(blocks)]
    h = analyse(stepped(amps, per_block=1), FS, F)
    assert h.n_blocks == blocks and len(h.fundamental_parts) == blocks
    assert h.stderr == pytest.approx(sem([a[0] for a in amps]), rel=1e-8)
    assert h.stderr_half == pytest.approx(sem([a[2] for a in amps]), rel=1e-8)


def test_the_number_of_sub_blocks_is_the_callers() -> None:
    """`n_blocks` is passed through `analyse`: two blocks of four periods each."""
    amps = [(1.0, 0.2, 0.1)] * 4 + [(1.2, 0.2, 0.1)] * 4
    h = analyse(stepped(amps, per_block=1), FS, F, n_blocks=2)
    assert h.n_blocks == 2
    np.testing.assert_allclose(np.abs(h.fundamental_parts), [1.0, 1.2], rtol=1e-9)
    assert h.stderr == pytest.approx(0.1, rel=1e-8)  # |1.2 − 1.0| / 2


def test_one_period_has_no_sub_blocks_and_no_honest_error() -> None:
    h = analyse(stepped([(1.0, 0.2, 0.1)], per_block=1), FS, F)
    assert h.n_blocks == 1 and h.fundamental_parts == ()
    assert h.stderr == h.stderr_second == h.stderr_half == math.inf
    assert h.amplitude == pytest.approx(1.0, rel=1e-9)


def test_the_level_is_the_records_mean_even_while_it_creeps() -> None:
    """A level creeping at 2 mm/s under the three components: over whole periods of f/2
    the sinusoids average to zero, so the level is np.mean of the analysed samples (the
    level at the middle of the span), to rounding."""
    n = 6 * PERIOD
    t = (1234 + np.arange(n + 37)) / FS  # 37 samples beyond the whole periods
    x = (
        3e-3
        + 2e-3 * t
        + 1e-5 * np.cos(2 * math.pi * F * t + 0.3)
        + 2e-6 * np.cos(4 * math.pi * F * t)
        + 1e-6 * np.sin(math.pi * F * t)
    )
    h = analyse(x, FS, F, start_index=1234)
    assert h.n_samples == n
    assert h.dc == pytest.approx(float(np.mean(x[:n])), rel=1e-12, abs=1e-16)
    assert h.dc == pytest.approx(3e-3 + 2e-3 * float(np.mean(t[:n])), rel=1e-12)


def test_any_positive_sample_rate_is_accepted() -> None:
    """Nothing in the method needs a sample rate above 1 S/s: a 0.5 S/s record of a
    0.1 Hz line (10 samples per period of f/2) is analysed like any other."""
    fs, f = 0.5, 0.1
    t = np.arange(80) / fs
    h = analyse(0.2 * np.cos(2 * math.pi * f * t - 0.6), fs, f)
    assert h.amplitude == pytest.approx(0.2, rel=1e-9)
    assert h.phase_rad == pytest.approx(-0.6, abs=1e-9)


def test_up_to_just_below_the_nyquist_frequency_is_analysed() -> None:
    """2f = 8 kHz at 20 kS/s is below Nyquist (10 kHz): analysed exactly."""
    f = 4000.0
    t = np.arange(400) / FS
    x = np.cos(2 * math.pi * f * t + 0.7) + 0.3 * np.cos(4 * math.pi * f * t + 0.5)
    h = analyse(x, FS, f)
    assert h.amplitude == pytest.approx(1.0, rel=1e-9)
    assert abs(h.second) == pytest.approx(0.3, rel=1e-9)
    assert np.angle(h.second) == pytest.approx(0.5, abs=1e-9)


def test_2f_at_the_nyquist_frequency_is_refused() -> None:
    """At 2f = fs/2 exactly the samples of a·cos(2ωt + φ) are a·cos φ·(−1)ⁿ: amplitude and
    phase of the second harmonic are not determined (the sampling theorem), so the lock-in
    refuses rather than return an arbitrary split."""
    tail = r" Hz is at or above the Nyquist frequency \(10000 Hz\)$"
    with pytest.raises(LockinError, match=r"^2f = 10000" + tail):
        analyse(np.zeros(800), FS, FS / 4)
    with pytest.raises(LockinError, match=r"^2f = 12000" + tail):
        analyse(np.zeros(1000), FS, 6000.0)


@pytest.mark.parametrize(
    ("freq_hz", "rate"), [(0.0, FS), (-5.0, FS), (10.0, 0.0), (10.0, -FS)]
)
def test_a_frequency_or_sample_rate_not_above_zero_is_refused(freq_hz, rate) -> None:
    with pytest.raises(LockinError, match=r"frequency .* Hz and sample rate must be > 0"):
        analyse(np.zeros(1000), rate, freq_hz)


def test_a_record_shorter_than_two_periods_is_refused_with_its_numbers() -> None:
    with pytest.raises(
        LockinError, match=r"^100 samples at 20000 S/s hold less than two periods of 10 Hz$"
    ):
        analyse(np.zeros(100), FS, 10.0)


def _harmonics(fundamental: complex, parts: tuple[complex, ...] = ()) -> Harmonics:
    return Harmonics(F, 0.0, fundamental, 0j, 0j, 0.0, 0.0, 0.0, 800, max(len(parts), 1), parts)


def test_the_hv_lag_is_the_phase_the_monitor_trails_the_command_by() -> None:
    t = np.arange(8 * PERIOD) / FS
    command = analyse(np.cos(2 * math.pi * F * t), FS, F)
    hv = analyse(2000.0 * np.cos(2 * math.pi * F * t - 0.3), FS, F)
    assert hv_lag_rad(hv, command) == pytest.approx(0.3, abs=1e-9)
    assert hv_lag_rad(command, hv) == pytest.approx(-0.3, abs=1e-9)


def test_a_transfer_needs_a_drive_at_f() -> None:
    response = _harmonics(3e-5 * np.exp(-0.5j))
    unit = _harmonics(1.0 + 0j)  # a drive of amplitude exactly one is a drive
    assert transfer(response, unit) == pytest.approx(3e-5 * np.exp(-0.5j))
    with pytest.raises(LockinError, match=r"^the drive has no component at f: no transfer"):
        transfer(response, _harmonics(0j))


def test_transfer_stderr_written_out_for_two_and_four_parts() -> None:
    """The per-component variance of the ratios' mean, Σ|ρ − ρ̄|²/(2(n − 1))/n, times the
    drive's amplitude: here with a drive part of exactly 1 V among them."""
    drive_parts = (1.0 + 0j, 1.1 + 0j, 0.9 + 0j, 1.0 + 0.1j)
    ratios = np.array([2.0, 2.2 + 0.1j, 1.9 - 0.2j, 2.1 + 0.05j])
    response = _harmonics(2.0 + 0j, tuple(ratios * np.array(drive_parts)))
    drive = _harmonics(1.0 + 0j, drive_parts)
    by_hand = math.sqrt(np.sum(np.abs(ratios - ratios.mean()) ** 2) / (2 * 3) / 4)
    assert transfer_stderr(response, drive) == pytest.approx(by_hand, rel=1e-12)
    two = transfer_stderr(_harmonics(2.0, (2.0, 2.4j)), _harmonics(1.0, (1.0 + 0j, 1.0 + 0j)))
    assert two == pytest.approx(math.sqrt((abs(2.4j - 2.0) ** 2 / 2) / 2 / 2), rel=1e-12)


def test_transfer_stderr_is_infinite_for_parts_that_do_not_pair() -> None:
    response = _harmonics(2.0, (2.0, 2.1, 1.9, 2.0))
    assert transfer_stderr(response, _harmonics(1.0, (1.0, 1.0))) == math.inf
    assert transfer_stderr(response, _harmonics(1.0, (1.0, 0j, 1.0, 1.0))) == math.inf
    assert transfer_stderr(_harmonics(2.0, (2.0,)), _harmonics(1.0, (1.0,))) == math.inf
