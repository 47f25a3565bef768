"""What a campaign run leaves: its folder, its sweeps' and tracking runs' outcomes, and
why it stopped early if it did. Its own module, so the campaign's runner (labrig.campaign)
and its figures (labrig.reports.campaign) both import it without importing each other."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from labrig.identify.learning import LearnStep
from labrig.measure.measurement import SweepOutcome
from labrig.measure.track_run import TrackOutcome


@dataclass(frozen=True)
class CampaignResult:
    folder: Path
    outcomes: tuple[SweepOutcome, ...]
    stopped_early: str | None
    tracks: tuple[TrackOutcome, ...] = ()
    learning: tuple[LearnStep, ...] = ()  # `[fit] after_each`: one per refit
