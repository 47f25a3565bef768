"""The posterior by MCMC: the proposal is exact (a known Gaussian is sampled with its own
moments, an oracle in closed form), the sampled film agrees with the least squares on the
hidden film, and its bad input is one line (exit 2)."""

from __future__ import annotations

import json

import emcee
import numpy as np
import pytest

from labrig.cli import main
from labrig.identify.parameters import DEFAULT_FREE
from labrig.identify.posterior import PosteriorSettings, _StudentT, sample_posterior
from labrig.identify.session_fit import load_problem


def test_the_independence_move_samples_a_known_gaussian_with_its_own_moments() -> None:
    """A proposal deliberately off (shifted, too wide, another shape) must still give the
    target's mean and covariance: the move's q(old)/q(new) factor is what makes it exact."""
    mean = np.array([0.3, -0.2])
    cov = np.array([[1.0, 0.8], [0.8, 2.0]])
    inv = np.linalg.inv(cov)

    def log_prob(x: np.ndarray) -> float:
        d = x - mean
        return -0.5 * float(d @ inv @ d)

    proposal = _StudentT(np.array([[3.0, 0.0], [0.0, 3.0]]), 5.0)
    sampler = emcee.EnsembleSampler(16, 2, log_prob, moves=emcee.moves.MHMove(proposal.propose))
    sampler.random_state = np.random.RandomState(3).get_state()
    sampler.run_mcmc(proposal.draw(np.random.default_rng(1), 16), 3000)
    flat = sampler.get_chain(discard=200, flat=True)
    assert np.allclose(flat.mean(axis=0), mean, atol=0.06)
    assert np.allclose(np.cov(flat.T), cov, atol=0.12)


def test_the_posterior_agrees_with_the_least_squares_on_the_hidden_film(hidden_run) -> None:
    """Wiring and consistency (the least squares is this package's own): every identified
    parameter's median within 3 of its least-squares σ, the 16-84 % interval of about the
    same width, the predictions kept for every data point."""
    problem = load_problem(hidden_run.start, [str(hidden_run.track), str(hidden_run.sweep)],
                           DEFAULT_FREE, None)
    result = problem.fit()
    post = sample_posterior(result, problem.sessions,
                            PosteriorSettings(steps=50, burn=10, seed=1))
    assert post.parameters() == tuple(n for n in DEFAULT_FREE if result.identified(n))
    for n in post.parameters():
        lo, mid, hi = post.quantiles(n)
        err = result.stderr(n)
        assert err is not None
        assert abs(mid - result.film.value(n)) < 3 * err, n
        assert 0.3 < (hi - lo) / (2 * err) < 3.0, n
    assert post.predictions.shape == (post.walkers * 40, result.n_points)
    assert np.all(np.isfinite(post.predictions))
    assert 0.15 < post.acceptance < 0.98


def test_the_pooled_chain_is_the_serial_chain_bit_for_bit(hidden_run) -> None:
    """Two processes (the walkers sent in chunks) against the serial path, the oracle, with
    the same seed: the same samples and predictions; and the CPU time is counted, the
    workers' included (decision 0056)."""
    problem = load_problem(hidden_run.start, [str(hidden_run.track), str(hidden_run.sweep)],
                           DEFAULT_FREE, None)
    result = problem.fit()
    settings = PosteriorSettings(steps=24, burn=8, seed=5)
    serial = sample_posterior(result, problem.sessions, settings)
    pooled = sample_posterior(result, problem.sessions,
                              PosteriorSettings(steps=24, burn=8, seed=5, processes=2))
    assert pooled.processes == 2 and serial.processes == 1
    assert np.array_equal(pooled.samples, serial.samples)
    assert np.array_equal(pooled.predictions, serial.predictions)
    assert np.isfinite(serial.cpu_seconds) and serial.cpu_seconds > 0
    # the workers evaluated the whole chain: their CPU time is counted with the parent's
    assert pooled.cpu_seconds > 0.5 * serial.cpu_seconds


def run(capsys, *args: str) -> tuple[int, str]:
    rc = main(["model", "fit", *args])
    return rc, capsys.readouterr().err.strip()


@pytest.mark.parametrize("option", ["--walkers", "--chain-steps", "--processes"])
def test_a_sampler_option_without_posterior_is_refused(
    hidden_run, tmp_path, capsys, option: str
) -> None:
    """The line names the flag as typed (`--chain-steps`, never its dest `--steps`, which
    is the tracker's voltage programme)."""
    out = tmp_path / "f.toml"
    rc, err = run(capsys, str(hidden_run.sweep), "--actuator", str(hidden_run.start),
                  "--out", str(out), option, "60")
    assert rc == 2 and len(err.splitlines()) == 1 and f"{option} needs --posterior" in err
    assert not out.exists()


def test_too_few_walkers_are_refused_before_anything_is_written(
    hidden_run, tmp_path, capsys
) -> None:
    out = tmp_path / "f.toml"
    rc, err = run(capsys, str(hidden_run.track), str(hidden_run.sweep), "--actuator",
                  str(hidden_run.start), "--out", str(out), "--posterior", "--walkers", "6")
    assert rc == 2 and len(err.splitlines()) == 1
    assert "--walkers 6: too few" in err
    assert not out.exists()


@pytest.mark.parametrize(("option", "value"), [("--chain-steps", "20"), ("--chain-steps", "0"),
                                               ("--walkers", "3"), ("--processes", "0")])
def test_sampler_settings_that_cannot_run_are_refused_before_the_fit(
    hidden_run, tmp_path, capsys, option: str, value: str
) -> None:
    out = tmp_path / "f.toml"
    rc, err = run(capsys, str(hidden_run.sweep), "--actuator", str(hidden_run.start),
                  "--out", str(out), "--posterior", option, value)
    assert rc == 2 and len(err.splitlines()) == 1 and f"{option} {value}" in err
    assert not out.exists()


def test_the_json_and_the_fitted_file_carry_the_posterior(hidden_run, tmp_path, capsys) -> None:
    """One sweep, μα and the damping free (its f_r and Q fix them): a two-dimensional
    posterior, quick; its median and quantiles in the JSON and in FITTED.toml's
    [fit.posterior], the pair plot written."""
    out = tmp_path / "f.toml"
    rc = main(["model", "fit", str(hidden_run.sweep), "--actuator", str(hidden_run.start),
               "--free", "mu_alpha_Pa,damping_ratio", "--out", str(out), "--posterior",
               "--walkers", "8",
               "--chain-steps", "60", "--report", str(tmp_path / "rep"), "--json"])
    assert rc == 0
    got = json.loads(capsys.readouterr().out)
    entry = got["posterior"]["parameters"]["damping_ratio"]
    assert entry["q16"] < entry["median"] < entry["q84"]
    sigma = got["parameters"]["damping_ratio"]["stderr"]
    assert entry["q84"] - entry["q16"] == pytest.approx(2 * sigma, rel=0.5)
    assert "[fit.posterior]" in out.read_text(encoding="utf-8")
    assert (tmp_path / "rep" / "pairs.png").stat().st_size > 1000
