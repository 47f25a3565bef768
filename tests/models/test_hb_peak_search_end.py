"""Where harmonic balance's peak search stops, and its looser nodes (decision 0057).

`_past_fold` against hand-made node sequences whose answer is known by construction; the
peak search at a folded cell against the time integration's branch peak is in
tests/models/test_branch_peak.py. Here: the search's curve ends where the rule says, and
its nodes at the looser tolerance give the peak of nodes at the peak's own tolerance (two
settings of the same code: self-consistency, named so).
"""

from __future__ import annotations

import pytest

from labrig.models.harmonic_balance import PEAK_RMS_RATIO, HBSettings, _past_fold, find_peak

#: a hardening peak: up to the fold at 480.3 Hz, back down the unstable branch
UP = [400.0, 440.0, 470.0, 479.0, 480.1]
UP_AMPS = [3.40, 3.50, 3.57, 3.597, 3.5984]


def test_past_fold_once_turned_back_below_the_peak_s_frequency_and_falling() -> None:
    freqs = [*UP, 480.26, 479.5]
    amps = [*UP_AMPS, 3.5980, 3.5956]
    assert _past_fold(amps, freqs)


def test_not_past_fold_with_only_one_node_beyond_the_maximum() -> None:
    assert not _past_fold([*UP_AMPS, 3.5980], [*UP, 480.26])


def test_not_past_fold_while_still_above_the_peak_s_frequency() -> None:
    """Turned back, but not yet below the maximum's frequency (the fold's refinement and
    the peak's need the nodes on both sides)."""
    assert not _past_fold([*UP_AMPS, 3.5980, 3.5970], [*UP, 480.4, 480.2])


def test_not_past_fold_where_the_amplitude_rises_again() -> None:
    freqs = [*UP, 480.26, 479.5, 478.0]
    amps = [*UP_AMPS, 3.5980, 3.5956, 3.5970]
    assert not _past_fold(amps, freqs)


def test_not_past_fold_on_a_curve_that_never_turns_back() -> None:
    """Past its maximum and falling, but rising in frequency all along: no fold (that
    curve ends by the half-amplitude rule instead)."""
    freqs = [240.0, 243.0, 244.0, 245.0, 247.0]
    amps = [1.0, 2.0, 2.2, 2.1, 1.5]
    assert not _past_fold(amps, freqs)


@pytest.mark.parametrize(("dc_V", "ac_V"), [(2150.0, 800.0), (5000.0, 800.0)])
def test_a_folded_search_ends_on_the_unstable_branch_just_past_its_fold(full, dc_V, ac_V) -> None:
    peak = find_peak(full, dc_V, ac_V, 0.02)
    pts = peak.curve.points
    top = max(range(len(pts)), key=lambda k: pts[k].amplitude)
    (fold,) = peak.curve.folds_hz
    assert not pts[-1].stable and pts[-1].freq_hz < pts[top].freq_hz
    assert len(pts) - top <= 4  # no node further down the unstable branch than needed
    assert all(p.stable for p in pts[: top + 1])
    assert pts[top].freq_hz <= fold + 1e-9 and peak.freq_hz <= fold + 1e-6


@pytest.mark.parametrize(("dc_V", "ac_V"), [(2500.0, 2000.0), (5000.0, 1200.0)])
def test_looser_nodes_give_the_peak_of_nodes_at_the_peak_s_tolerance_self_consistency(
    full, dc_V, ac_V
) -> None:
    loose = find_peak(full, dc_V, ac_V, 0.02)
    tight = find_peak(full, dc_V, ac_V, 0.02, HBSettings(peak_node_residual_tol=None))
    # the peak's re-solved nodes are held to PEAK_RMS_RATIO × its tolerance in the RMS
    # measure, the tight search's nodes to its tolerance itself (decision 0063): 87 against
    # 137 harmonics at 5 kV + 1.2 kV, 55 against 87 at 2.5 kV + 2 kV (measured 3.9e-5 and
    # 1.1e-4 Hz apart; before 0063, with both at the max norm's 1e-3, within 1e-5)
    assert loose.freq_hz == pytest.approx(tight.freq_hz, abs=3e-4)
    assert loose.amplitude == pytest.approx(tight.amplitude, rel=1e-5)
    # fewer harmonics away from the peak; the three nodes around it at the peak's tolerance
    pts = loose.curve.points
    top = max(range(len(pts)), key=lambda k: pts[k].amplitude)
    assert all(p.residual <= PEAK_RMS_RATIO * 1e-3 for p in pts[top - 1 : top + 2])
    assert sum(p.harmonics for p in pts) < sum(p.harmonics for p in tight.curve.points)
    assert loose.curve.settings.residual_tol == pytest.approx(3e-2)


def test_node_tolerance_must_be_positive() -> None:
    from labrig.models import ModelError

    with pytest.raises(ModelError, match="tolerances must be > 0"):
        HBSettings(peak_node_residual_tol=0.0)


def test_nodes_that_no_longer_bracket_the_peak_send_the_search_to_tight_nodes_wiring(
    full, monkeypatch
) -> None:
    """Where the nodes solved again to the peak's tolerance no longer bracket a maximum,
    the search is run again with every node at the peak's tolerance (forced here by
    lowering the middle node: wiring, the answer is the tight search's own)."""
    import dataclasses

    import labrig.models.harmonic_balance as hb_module

    tight = find_peak(full, 2500.0, 1600.0, 0.02, HBSettings(peak_node_residual_tol=None))
    real = hb_module._reconverged
    calls = []

    def lowered(hb, points, i, tol):
        out = list(real(hb, points, i, tol))
        if not calls and isinstance(points, tuple):  # the peak's (a fold's gets a list)
            calls.append(i)
            out[i] = dataclasses.replace(out[i], amplitude=0.5 * out[i].amplitude)
        return tuple(out)

    monkeypatch.setattr(hb_module, "_reconverged", lowered)
    got = find_peak(full, 2500.0, 1600.0, 0.02)
    assert calls  # the lowered node was seen
    assert got.freq_hz == tight.freq_hz and got.amplitude == tight.amplitude
    assert got.curve.settings.residual_tol == tight.curve.settings.residual_tol


def test_a_search_asked_for_a_tight_peak_keeps_every_node_at_its_tolerance(full) -> None:
    """Below PEAK_NODE_LOOSE_FROM the curve's nodes are the ones used (orbit start states),
    so none is looser than the peak's tolerance."""
    tight = find_peak(full, 2500.0, 800.0, 0.02, HBSettings(peak_residual_tol=1e-6))
    assert tight.curve.settings.residual_tol == 1e-6
    assert all(p.residual <= 1e-6 for p in tight.curve.points)
