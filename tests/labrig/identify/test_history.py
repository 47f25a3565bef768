"""The creep model along a history: the compiled loops (labrig.identify.history_compiled)
against the Python loops they replace.

The oracle is the Python path (`FilmAlongHistory(..., compiled=False)`: the full model's
own `accel`, `daccel` and `dashpot_rate`, Newton and the statics' bracketing search), which
the compiled loops must reproduce bit for bit: the posterior's chain is then the one the
Python path would have drawn with the same seed (decision 0056)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from labrig.identify import history_compiled
from labrig.identify.datasets import History, read_session
from labrig.identify.history import FilmAlongHistory, _merged_history
from labrig.identify.parameters import Film
from labrig.identify.residuals import predict
from labrig.models import FullModel, ModelError, equilibrium
from labrig.models.parameters import load_actuator
from labrig.models.statics import all_equilibria


def _steps_history(seed: int) -> History:
    """DC steps 500-4500 V held 20 s in 0.1 s blocks, with the drive's vibration (stretch
    amplitude up to 0.1, as a tracking run's at resonance) and block-to-block noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 100.0, 0.1)
    phi = np.repeat([500.0, 1500.0, 2500.0, 3500.0, 4500.0], t.size // 5)
    phi = np.sqrt(phi**2 + 100.0**2 / 2) + rng.normal(0.0, 2.0, t.size)
    amp = np.clip(phi / 45_000.0 + rng.normal(0.0, 0.002, t.size), 0.0, None)
    return History(t, phi, None, amp)


def _film(seed: int) -> FullModel:
    """The paper's film with its material moved by up to ±20 %."""
    rng = np.random.default_rng(seed)
    p = load_actuator()
    factor = rng.uniform(0.8, 1.2, 5)
    return FullModel(
        dataclasses.replace(
            p,
            mu_alpha_Pa=p.mu_alpha_Pa * factor[0],
            J_alpha=p.J_alpha * factor[1],
            mu_beta_Pa=p.mu_beta_Pa * factor[2],
            J_beta=p.J_beta * factor[3],
            tau_v_s=p.tau_v_s * factor[4],
        )
    )


@pytest.mark.parametrize("seed", range(4))
def test_the_compiled_creep_equals_the_python_loops_bit_for_bit(seed: int) -> None:
    model = _film(seed)
    history = _steps_history(seed)
    fast = FilmAlongHistory(model, history)
    slow = FilmAlongHistory(model, history, compiled=False)
    assert fast._constants is not None and slow._constants is None
    assert np.array_equal(fast.zeta, slow.zeta)
    assert np.ptp(fast.zeta) > 1e-3  # the film crept: the loop did something
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0.0, 99.9, 60))
    phi = np.interp(t, history.time_s, history.phi_rms_V)
    a, b = fast.expansion(t, phi), slow.expansion(t, phi)
    for name in ("stretch", "g1", "g2", "g3"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_the_compiled_bracketing_search_is_the_statics_equilibrium_bit_for_bit() -> None:
    """The first solve of each chain, without a guess: the compiled walk over the statics'
    grid with scipy's brentq loop against `models.statics.equilibrium` itself, on films
    softened and stiffened by up to 20x and voltages up to 200 kV (where some have two
    roots, one stable), at dashpot states about the pre-stretch."""
    p0 = load_actuator()
    rng = np.random.default_rng(2)
    #: (μα, μβ, Jα, Jβ, k, Φ, ζ/λ1p) with three roots, two of them stable (found by a search)
    fixed = [
        (57827.14, 46781.48, 30.725, 59.482, 371.57, 130549.5, 1.29534),
        (30273.49, 12340.97, 30.900, 118.93, 325.34, 171519.4, 1.31594),
    ]
    cases = fixed + [
        (
            p0.mu_alpha_Pa * rng.uniform(0.05, 1.5),
            p0.mu_beta_Pa * rng.uniform(0.05, 1.5),
            p0.J_alpha * rng.uniform(0.3, 2.0),
            p0.J_beta * rng.uniform(0.3, 2.0),
            p0.spring_stiffness_N_per_m * rng.uniform(0.0, 1.5),
            float(rng.choice([rng.uniform(0.0, 6000.0), rng.uniform(0.0, 200_000.0)])),
            float(rng.uniform(0.8, 1.6)),
        )
        for _ in range(300)
    ]
    several = 0
    for mu_a, mu_b, j_a, j_b, k, phi, ratio in cases:
        p = dataclasses.replace(
            p0,
            mu_alpha_Pa=mu_a,
            mu_beta_Pa=mu_b,
            J_alpha=j_a,
            J_beta=j_b,
            spring_stiffness_N_per_m=k,
        )
        model = FullModel(p)
        zeta = model.zeta_default * ratio
        along = FilmAlongHistory(model, History(np.zeros(1), np.zeros(1), None))
        got = along._solve(phi, zeta, None)
        try:
            expected = equilibrium(model, phi, zeta).stretch
        except ModelError:
            expected = math.nan
        assert got == expected or (math.isnan(got) and math.isnan(expected)), (phi, zeta)
        several += sum(r.stable for r in all_equilibria(model, phi, zeta)) > 1
    assert several >= 2  # the choice among stable roots was exercised


def test_a_recorded_tracking_run_and_sweep_are_predicted_bit_for_bit(
    hidden_run, monkeypatch
) -> None:
    """Every data set of the virtual bench's sessions (f_r with the backbone, the stretch,
    the sweep's curve and capacitance), at the plant's own film."""
    sessions = [read_session(hidden_run.track), read_session(hidden_run.sweep)]
    film = Film(hidden_run.truth, 0.05)
    fast = predict(film, sessions, np.array([3e-4, 0.0]))
    original = FilmAlongHistory.__init__

    def python_only(self, model, history, compiled=True):
        original(self, model, history, compiled=False)

    monkeypatch.setattr(FilmAlongHistory, "__init__", python_only)
    slow = predict(film, sessions, np.array([3e-4, 0.0]))
    assert len(fast) == len(slow) >= 5
    for x, y in zip(fast, slow, strict=True):
        assert np.array_equal(x, y)


def test_a_failed_newton_solve_is_done_in_python_and_the_loops_resume(monkeypatch) -> None:
    """A compiled loop that stops at a step or point (as it does where Newton fails) hands
    it to the Python path, which does it (bracketing search included) and resumes the
    compiled loop after it: the result is still the Python path's."""
    model = _film(7)
    history = _steps_history(7)
    heun, chain = history_compiled.heun, history_compiled.newton_chain
    stops = {"heun": 0, "chain": 0}

    def heun_stopping(t, v, a, zeta, lam, start, c, two):
        stop = start + 7  # the step "whose Newton fails"
        if stop >= t.size - 1:
            return heun(t, v, a, zeta, lam, start, c, two)
        done, lam = heun(t[: stop + 1], v[: stop + 1], a[: stop + 1], zeta, lam, start, c, two)
        stops["heun"] += 1
        return done, lam

    def chain_stopping(phi, zeta, out, start, guess, c):
        stop = start + 5
        if stop >= phi.size:
            return chain(phi, zeta, out, start, guess, c)
        stops["chain"] += 1
        return chain(phi[:stop], zeta[:stop], out, start, guess, c)

    monkeypatch.setattr(history_compiled, "heun", heun_stopping)
    monkeypatch.setattr(history_compiled, "newton_chain", chain_stopping)
    calls = []
    solve = FilmAlongHistory._solve

    def counted(self, phi, zeta, guess):
        calls.append(guess)
        return solve(self, phi, zeta, guess)

    monkeypatch.setattr(FilmAlongHistory, "_solve", counted)
    fast = FilmAlongHistory(model, history)
    t = np.linspace(1.0, 99.0, 40)
    phi = np.interp(t, history.time_s, history.phi_rms_V)
    ex = fast.expansion(t, phi)
    assert stops["heun"] > 5 and stops["chain"] > 3
    assert any(g is not None for g in calls)  # the handed-over solves had their guess
    monkeypatch.undo()
    slow = FilmAlongHistory(model, history, compiled=False)
    assert np.array_equal(fast.zeta, slow.zeta)
    assert np.array_equal(ex.stretch, slow.expansion(t, phi).stretch)


def test_wiring_a_moved_start_state_reuses_the_merged_steps() -> None:
    """Wiring only: the merge is kept by the history's arrays, so the posterior's moved
    start state (a new `History` with the same arrays) does not merge again; other arrays
    are merged anew."""
    history = _steps_history(0)
    first = _merged_history(history)
    assert _merged_history(dataclasses.replace(history, zeta0=1.23)) is first
    other = dataclasses.replace(history, time_s=history.time_s.copy())
    assert _merged_history(other) is not first
    assert all(np.array_equal(x, y) for x, y in zip(_merged_history(other), first, strict=True))
