"""A campaign's `[[track]]` table with `refit_each_step = true`: read, refused where it
cannot apply (one line), and run. The plant is the shipped virtual bench, whose film is the
start file's: the oracle for the refit is that the true band offset is 0 Hz."""

from __future__ import annotations

import pytest

from labrig.campaign import load_campaign, run_campaign
from labrig.models import ConfigError
from tests.labrig.test_campaign import QUICK, write

NO_SWEEP = QUICK.replace("[[sweep]]\ndc_V = 2150\nac_V = 30\n", "")


@pytest.mark.parametrize(
    ("track", "message"),
    [
        (
            'ac_V = 150\nramp = "1000:2000@20"\nrefit_each_step = true\n',
            "refit_each_step.*needs steps or a list",
        ),
        ('ac_V = 150\nsteps = [1000]\nhold_s = 2\nrefit_each_step = "yes"\n', "refit_each_step"),
    ],
)
def test_a_bad_refit_key_is_one_line(tmp_path, track, message) -> None:
    with pytest.raises(ConfigError, match=message) as err:
        load_campaign(write(tmp_path, QUICK + "[[track]]\n" + track))
    assert "\n" not in str(err.value)


def test_a_campaign_track_refits_between_its_steps(sim_config, tmp_path) -> None:
    text = NO_SWEEP + (
        "[[track]]\nac_V = 150\nsteps = [1150, 2150]\nhold_s = 8\nrefit_each_step = true\n"
    )
    campaign = load_campaign(write(tmp_path, text))
    assert campaign.tracks[0].refit_each_step is True
    result = run_campaign(campaign, sim_config, tmp_path / "c")
    assert result.stopped_early is None
    (track,) = result.tracks
    assert len(track.refits) == 1 and not track.refits[0].failed, track.refits[0].message
    shifts = [
        float(e.message.partition("=")[2])
        for e in track.events
        if e.kind == "setting" and e.message.startswith("band_offset_Hz=")
    ]
    assert shifts and abs(shifts[-1]) < 0.5  # the plant's film is the start film's
