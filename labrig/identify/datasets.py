"""The recorded quantities a film model predicts, read from labrig's sessions.

Only what a real bench records is read: `/raw`, `/track`, `/analysis` and the settings in
`config`. The virtual plant's own film (`plant_actuator`) and its truth are never opened:
an identification on the virtual bench sees what it would see on hardware.

Each data set carries its own standard errors:

- **f_r (tracking)**: the locked `/track` rows on a steady voltage, averaged in bins of
  `BIN_S`. A bin's σ is the standard error of its mean from its own rows, corrected for
  their correlation by batch means (`bin_sigma`): the rows are averaged in batches of whole
  dither periods (the loop's output carries the dither's ripple and is correlated over a
  few rows), a line through the batch means takes out the creep within the bin, and the
  batch means' scatter about it, pooled over the bins of one voltage level (the noise is
  stationary within a hold), gives σ²/m for a bin of m batches. The rows' own
  `freq_stderr_Hz` is about ten times that (it is one row's, and a bin averages 40):
  docs/identification.md gives the measured ratio to the Allan deviation. The whole set
  may be offset by `TRACK_SYSTEMATIC_HZ` (the loop's bias, common to every bin) and each
  voltage level by `TRACK_LEVEL_HZ` (the model's error there, common to the level's bins),
  and its σ scaled by a fitted noise scale (`DataSet.noise_scale`).
  The drive's vibration amplitude (`amplitude_m`) goes with each point: the model's
  backbone correction needs it. The recorded f_r is the phase loop's output, which follows
  a drifting f_r a fixed time behind (`loop_lag_s`, the set's `lag_s`: the model is read
  that much earlier; docs/decisions/0060).
- **f_r (sweep)**: the SDOF fit's `resonance_Hz` ± `resonance_stderr_Hz` at
  `fit_reference_time_s`, floored at `SWEEP_FLOOR_HZ`.
- **Q**: one point per session: the tracker's dither Q (the mean over its bins) or the
  sweep fit's Q, with relative floors (`TRACK_Q_FLOOR`, `SWEEP_Q_FLOOR`: the spread of
  the bias each reads on the virtual bench, common to every bin and so not averaged down;
  the bias itself is in the model's prediction of the reading).
- **static stretch**: the laser's mean over each tracking window (a least-squares fit of
  a constant plus the drive's f and 2f over the window), minus its mean at 0 V before the
  first voltage, averaged per bin; σ by batch means as for f_r, with the zero's error in
  quadrature; a fitted noise scale as for f_r; the whole set scaled by
  the laser's calibration (`LASER_SCALE_SYSTEMATIC`), each level offset by
  `STRETCH_LEVEL_M`.

A sweep's whole response curve and its capacitance (the current monitor) are read by
`labrig.identify.sweep_curves.with_curves`, which adds them to what this module reads.

Every session also gives its voltage history: the HV monitor's rms over `HISTORY_S`
blocks, the effective static voltage √(Φ_DC² + Φ_AC²/2) that the creep and the
electrostatic stiffness see.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from labrig.models import ActuatorParams, ConfigError
from labrig.models.config_reader import ConfigReader
from labrig.models.parameters import read_actuator
from labrig.session.store import Session, open_session

#: Tracking rows are averaged over bins of this length (s).
BIN_S = 2.0
#: A bin's rows are averaged in batches of whole dither periods at least this long (s):
#: longer than the loop's correlation (a few rows), short enough for 4-5 batches a bin.
BATCH_S = 0.4
#: A tracking run's dither half-period in rows where its settings do not say
#: (`TrackSettings.dither_windows`' default).
DITHER_WINDOWS = 2
#: A bin is a steady-voltage bin when its measured DC spans less than this (V).
STEADY_V = 20.0
#: Length of the blocks of the voltage history (s).
HISTORY_S = 0.1
#: A tracking run's loop bandwidth where its settings do not say (`TrackSettings`' default).
LOOP_BANDWIDTH_HZ = 1.0
#: Below this |HV| (V) the drive counts as off (the laser's zero before the first voltage).
ZERO_V = 20.0
#: Systematic errors (measured on the virtual bench against the plant's truth:
#: docs/identification.md, "What the data can tell"). A data set of many points carries
#: its own as a common offset (`DataSet.systematic`); a one-point set adds it in quadrature.
TRACK_SYSTEMATIC_HZ = 0.003  # the loop's bias against the model: +0.9 … +2.7 mHz (0064;
#: −0.02 Hz before the tracker's step transient was corrected over the demodulated span)
TRACK_LEVEL_HZ = 0.0025  # the model's error at one voltage: −2.3 … +2.3 mHz (0064; was 5 mHz)
LASER_SCALE_SYSTEMATIC = 1e-3  # the laser's analog scaling (mm/V), calibrated to 0.1 %
STRETCH_LEVEL_M = 0.5e-6  # the model's error at one voltage (the vibration's mean)
SWEEP_FLOOR_HZ = 0.01
#: the Q readings' relative σ floors: the spread of each estimator's bias on the virtual
#: bench (the bias itself, 4.2 % and 0.9 % low, is modelled: `residuals.Q_READ_BIAS`,
#: docs/decisions/0050): the dither's over seeds; the sweep's over seeds (0.07 %) and over
#: the two experiment designs measured (0.81 % and 1.00 % low)
TRACK_Q_FLOOR = 0.03
SWEEP_Q_FLOOR = 0.0015


@dataclass(frozen=True)
class History:
    """A session's voltage history: block mid-times and the rms HV over each block."""

    time_s: np.ndarray
    phi_rms_V: np.ndarray
    zeta0: float | None  # the film's dashpot state at t = 0 (None: relaxed)
    #: the vibration's stretch amplitude per block (tracking: the rows' `amplitude_m`/L1;
    #: empty where unknown, taken as none): it shifts the mean stretch the dashpot follows
    amplitude: np.ndarray = field(default_factory=lambda: np.zeros(0))


@dataclass(frozen=True)
class Common:
    """An error common to a data set's points with a fixed shape per point: the points are
    moved by β·sigma·shape, β with a unit Gaussian prior (a delay of the acquisition chain,
    a parasitic capacitance: `labrig.identify.sweep_curves`)."""

    name: str
    sigma: float  # the prior's σ, in the nuisance's own unit (s, F)
    shape: np.ndarray  # ∂(value)/∂(nuisance) per point


@dataclass(frozen=True)
class DataSet:
    """One kind of recorded quantity from one session."""

    kind: str
    session: str
    time_s: np.ndarray
    phi_rms_V: np.ndarray  # the effective static voltage at each point
    dc_V: np.ndarray  # the measured DC at each point (for tables and figures)
    value: np.ndarray
    sigma: np.ndarray
    amplitude: np.ndarray = field(default_factory=lambda: np.zeros(0))  # stretch amplitude
    ref_time_s: float = 0.0  # stretch: the time of the laser's zero (0 V)
    #: σ of an error common to every point (a bias of the method or a calibration, the same
    #: in each bin so never averaged down); the fit carries it as a nuisance parameter with
    #: this Gaussian prior: an offset (in the data's unit) or, with `relative`, a scale
    systematic: float = 0.0
    relative: bool = False
    #: σ of an offset common to the points of one voltage level (the model's error at that
    #: voltage: the same in each of the level's bins), one nuisance parameter per level
    level_systematic: float = 0.0
    #: whether the fit scales this set's σ by a noise scale of its own (fitted with the
    #: film, docs/decisions/0045): a set of many points whose σ come from their own scatter;
    #: a one-point set has no scatter to fit one from
    noise_scale: bool = False
    #: the drive frequency of each point (the response curve, the capacitance)
    freq_Hz: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: common errors with a shape of their own (`Common`), fitted as nuisance parameters
    commons: tuple[Common, ...] = ()
    #: the model that predicts this set where it is not the kind's (`residuals.MODEL_USED`)
    model: str = ""
    #: how long the recorded value lags the quantity (s): the model is read at
    #: `time_s − lag_s` (a tracking run's f_r: the phase loop's lag, `loop_lag_s`)
    lag_s: float = 0.0

    @property
    def levels(self) -> np.ndarray:
        """The voltage level of each point (its DC to the nearest `STEADY_V` × 5)."""
        return _levels(self.dc_V)

    @property
    def name(self) -> str:
        return f"{self.kind} ({Path(self.session).name})"

    def __len__(self) -> int:
        return int(self.value.size)


@dataclass(frozen=True)
class SessionData:
    path: Path
    kind: str  # "tracking" or "sweep"
    actuator: ActuatorParams  # the film the bench believed (recorded with the session)
    history: History
    datasets: tuple[DataSet, ...]
    #: one line per data set the session could hold and does not give the fit: absent,
    #: not resolved, or not predicted by a model the fit evaluates (and why)
    notes: tuple[str, ...] = ()


def session_files(paths: list[str] | list[Path]) -> list[tuple[Path, bool]]:
    """(session file, whether it came from a folder): each path a file, or a campaign
    folder (its *.h5, in name order)."""
    out: list[tuple[Path, bool]] = []
    for p in map(Path, paths):
        if p.is_dir():
            found = sorted(p.glob("*.h5"))
            if not found:
                raise ConfigError(f"{p}: a folder without any session (*.h5)")
            out.extend((f, True) for f in found)
        elif not p.exists():
            raise ConfigError(f"{p}: no such session file or folder")
        else:
            out.append((p, False))
    return out


def read_session(path: Path) -> SessionData:
    """Every data set one session holds (possibly none: the caller refuses that)."""
    return session_data(open_session(path))


def session_data(session: Session) -> SessionData:
    """Every data set of a session read back, or of one held in memory (a tracking run's
    own data so far, refitted between its steps: labrig.identify.step_learning)."""
    path = session.path
    config = str(session.attrs.get("config", ""))
    text = str(session.attrs.get("actuator", ""))
    if not text:
        raise ConfigError(f"{path}: no actuator recorded with the session")
    actuator = read_actuator(ConfigReader.parse(text, f"{path} (actuator)"))
    if "\n[track]" in config:
        kind = "tracking"
        table = tomllib.loads("[track]" + config.split("\n[track]", 1)[1])["track"]
        zeta0 = table.get("film_zeta")
        dither = int(table.get("dither_windows", DITHER_WINDOWS))
        bandwidth = float(table.get("bandwidth_Hz", LOOP_BANDWIDTH_HZ))
    elif "\n[sweep]" in config:
        kind, zeta0, dither, bandwidth = "sweep", None, DITHER_WINDOWS, LOOP_BANDWIDTH_HZ
    else:
        raise ConfigError(f"{path}: neither a sweep nor a tracking session")
    history = _history(session, zeta0)
    if kind == "tracking" and session.track is not None and session.track.size:
        rows = session.track
        a = np.interp(
            history.time_s, rows["time_s"], rows["amplitude_m"] / actuator.L1_m, left=0.0, right=0.0
        )
        history = dataclasses.replace(history, amplitude=a)
    sets = (
        _tracking_sets(session, history, dither, bandwidth)
        if kind == "tracking"
        else _sweep_sets(session, history)
    )
    return SessionData(path, kind, actuator, history, tuple(s for s in sets if len(s)))


# -- the voltage history ---------------------------------------------------------------------
def _history(session: Session, zeta0: float | None) -> History:
    hv = session.raw["hv_monitor_V"]
    n = max(1, round(HISTORY_S * session.sample_rate_Hz))
    blocks = hv.size // n
    if blocks == 0:  # nothing recorded: no data set will need the history
        return History(np.zeros(0), np.zeros(0), None if zeta0 is None else float(zeta0))
    rms = np.sqrt(np.mean(hv[: blocks * n].reshape(blocks, n) ** 2, axis=1))
    t = (np.arange(blocks) + 0.5) * n / session.sample_rate_Hz
    return History(t, rms, None if zeta0 is None else float(zeta0))


def _phi_rms(session: Session, t0: float, t1: float) -> float:
    fs = session.sample_rate_Hz
    hv = session.raw["hv_monitor_V"][max(0, int(t0 * fs)) : max(int(t0 * fs) + 1, int(t1 * fs))]
    return float(np.sqrt(np.mean(hv**2)))


# -- tracking --------------------------------------------------------------------------------
def loop_lag_s(bandwidth_Hz: float, window_s: float) -> float:
    """How far the phase loop's output lags a steadily drifting f_r (s).

    The loop (`labrig.measure.pll.PiLoop`, updated once a window T) moves its output u by
    Kp·Δε + g·ε with ε = f̂ − u and g = 1 − e^{−2πBT}; on a ramp of f̂ it settles where
    g·ε = ṙT, and the output it reports after the update is f̂ − ṙ·T·(1/g − 1): a lag of
    T·(1/g − 1), whatever Kp: 0.136 s at 1 Hz and 50 ms windows, 4.3 mHz where the creep
    moves f_r by 32 mHz/s (the 500 V hold's start in the recovery run), 1.1 mHz at 8 mHz/s."""
    g = 1.0 - math.exp(-2.0 * math.pi * bandwidth_Hz * window_s)
    return window_s * (1.0 / g - 1.0)


def _tracking_sets(
    session: Session,
    history: History,
    dither_windows: int,
    bandwidth_Hz: float = LOOP_BANDWIDTH_HZ,
) -> list[DataSet]:
    rows = session.track
    if rows is None or rows.size == 0:
        return []
    times = session.track["time_s"]
    window_s = float(np.median(np.diff(times))) if times.size > 1 else 0.05
    rows = rows[rows["locked"] & np.isfinite(rows["freq_Hz"])]
    if rows.size == 0:
        return []
    name = str(session.path)
    batch = batch_rows(window_s, dither_windows)
    means = _window_means(session, rows, window_s)
    zero = _laser_zero(session)
    bins = np.floor(rows["time_s"] / BIN_S).astype(int)
    cols: dict[str, list[float]] = {k: [] for k in ("t", "phi", "dc", "f", "a", "q")}
    f_batches: list[tuple[np.ndarray, np.ndarray]] = []
    x_batches: list[tuple[np.ndarray, np.ndarray]] = []
    for b in np.unique(bins):
        sel = bins == b
        if sel.sum() < batch or np.ptp(rows["dc_V"][sel]) > STEADY_V:
            continue
        r = rows[sel]
        t0, t1 = float(r["time_s"][0]), float(r["time_s"][-1])
        tb, fb = batch_means(r["time_s"], r["freq_Hz"], batch)
        f_batches.append((tb, fb))
        x_batches.append(batch_means(r["time_s"], means[sel], batch))
        cols["t"].append(float(np.mean(tb)))
        cols["phi"].append(_phi_rms(session, t0 - window_s / 2, t1 + window_s / 2))
        cols["dc"].append(float(np.mean(r["dc_V"])))
        cols["f"].append(float(np.mean(fb)))
        cols["a"].append(float(np.mean(r["amplitude_m"])))
        q = r["q"][np.isfinite(r["q"]) & np.isfinite(r["q_stderr"])]
        cols["q"].append(float(np.mean(q)) if q.size else math.nan)
    c = {k: np.asarray(v, dtype=float) for k, v in cols.items()}
    if c["t"].size == 0:
        return []
    levels = _levels(c["dc"])
    sf = bin_sigma(f_batches, levels)
    L1 = _l1(session)
    out = [
        DataSet(
            "f_track",
            name,
            c["t"],
            c["phi"],
            c["dc"],
            c["f"],
            sf,
            c["a"] / L1,
            systematic=TRACK_SYSTEMATIC_HZ,
            level_systematic=TRACK_LEVEL_HZ,
            noise_scale=True,
            lag_s=loop_lag_s(bandwidth_Hz, window_s),
        ),
    ]
    ok = np.isfinite(c["q"])
    if ok.any():  # one point: the dither's bias is common to every bin, so it is not averaged
        q = c["q"][ok]
        sq = math.hypot(float(np.std(q)) / math.sqrt(q.size), TRACK_Q_FLOOR * float(np.mean(q)))
        out.append(
            DataSet(
                "q",
                name,
                c["t"][ok][:1],
                c["phi"][ok][:1],
                c["dc"][ok][:1],
                np.array([float(np.mean(q))]),
                np.array([sq]),
            )
        )
    if zero is not None:
        x = np.array([float(np.mean(xb)) if xb.size else math.nan for _, xb in x_batches])
        sx = np.hypot(bin_sigma(x_batches, levels), zero[1])
        ok = np.isfinite(x) & np.isfinite(sx)
        out.append(
            DataSet(
                "stretch",
                name,
                c["t"][ok],
                c["phi"][ok],
                c["dc"][ok],
                x[ok] - zero[0],
                sx[ok],
                c["a"][ok] / L1,
                ref_time_s=zero[2],
                systematic=LASER_SCALE_SYSTEMATIC,
                relative=True,
                level_systematic=STRETCH_LEVEL_M,
                noise_scale=True,
            )
        )
    return out


def batch_rows(window_s: float, dither_windows: int) -> int:
    """Rows per batch: whole dither periods (2·`dither_windows` rows), at least `BATCH_S`."""
    period = 2 * max(1, int(dither_windows))
    return period * max(1, math.ceil(BATCH_S / (period * window_s) - 1e-9))


def batch_means(t: np.ndarray, y: np.ndarray, rows: int) -> tuple[np.ndarray, np.ndarray]:
    """(mid-times, means) of consecutive batches of `rows` rows (a last partial batch and a
    batch with a non-finite value are left out)."""
    k = t.size // rows
    tb = np.asarray(t[: k * rows], dtype=float).reshape(k, rows).mean(axis=1)
    yb = np.asarray(y[: k * rows], dtype=float).reshape(k, rows).mean(axis=1)
    ok = np.isfinite(yb)
    return tb[ok], yb[ok]


def bin_sigma(batches: list[tuple[np.ndarray, np.ndarray]], levels: np.ndarray) -> np.ndarray:
    """σ of each bin's mean from batch means: the scatter of the batch means about a line
    through them (the creep within the bin taken out), pooled over the bins of one level
    (or over every bin, where no bin of that level has three batches), over √m.

    Batches of whole dither periods longer than the loop's correlation are nearly
    independent, so this is the standard error of the mean corrected for the rows'
    correlation (the batch-means estimator); NaN where no bin has three batches."""
    rss = np.zeros(len(batches))
    dof = np.zeros(len(batches))
    for i, (tb, yb) in enumerate(batches):
        if yb.size >= 3:
            fit = np.polyfit(tb - tb.mean(), yb, 1)
            rss[i] = float(np.sum((yb - np.polyval(fit, tb - tb.mean())) ** 2))
            dof[i] = yb.size - 2
    total = rss.sum() / dof.sum() if dof.sum() > 0 else math.nan
    out = np.full(len(batches), math.nan)
    for i, (_, yb) in enumerate(batches):
        same = levels == levels[i]
        var = rss[same].sum() / dof[same].sum() if dof[same].sum() > 0 else total
        if yb.size:
            out[i] = math.sqrt(var / yb.size)
    return out


def _levels(dc_V: np.ndarray) -> np.ndarray:
    """The voltage level of each point, as `DataSet.levels` numbers it."""
    return np.round(np.asarray(dc_V) / (5 * STEADY_V)).astype(int)


def _l1(session: Session) -> float:
    text = str(session.attrs["actuator"])
    return read_actuator(ConfigReader.parse(text, f"{session.path} (actuator)")).L1_m


def _laser_zero(session: Session) -> tuple[float, float, float] | None:
    """(mean, its standard error, time) of the laser before the first voltage, or None."""
    hv, disp = session.raw["hv_monitor_V"], session.raw["displacement_m"]
    fs = session.sample_rate_Hz
    on = np.flatnonzero(np.abs(hv) > ZERO_V)
    end = int(on[0]) if on.size else hv.size
    end = min(end, int(0.5 * fs))
    if end < 0.05 * fs:
        return None
    d = disp[:end]
    d = d[np.isfinite(d)]
    if d.size < 10:
        return None
    return float(np.mean(d)), float(np.std(d) / math.sqrt(d.size)), 0.5 * end / fs


def _window_means(session: Session, rows: np.ndarray, window_s: float) -> np.ndarray:
    """The laser's mean over each row's window: a constant plus f and 2f, least squares."""
    fs = session.sample_rate_Hz
    disp = session.raw["displacement_m"]
    half = window_s / 2
    out = np.full(rows.size, np.nan)
    for i, (t, f) in enumerate(zip(rows["time_s"], rows["drive_freq_Hz"], strict=True)):
        a, b = round((t - half) * fs), round((t + half) * fs)
        if a < 0 or b > disp.size or b - a < 10:
            continue
        y = disp[a:b]
        if not np.all(np.isfinite(y)):
            continue
        tt = np.arange(a, b) / fs
        w = 2 * math.pi * f * tt
        design = np.column_stack(
            [np.ones_like(tt), np.cos(w), np.sin(w), np.cos(2 * w), np.sin(2 * w)]
        )
        out[i] = np.linalg.lstsq(design, y, rcond=None)[0][0]
    return out


# -- sweeps ----------------------------------------------------------------------------------
def _sweep_sets(session: Session, history: History) -> list[DataSet]:
    a = session.analysis
    if a.get("fit_status") != "ok" or not _finite(a.get("resonance_Hz")):
        return []
    name = str(session.path)
    t_ref = float(a.get("fit_reference_time_s", math.nan))
    t0, t1 = float(a.get("fit_time_from_s", math.nan)), float(a.get("fit_time_to_s", math.nan))
    if not (_finite(t_ref) and _finite(t0) and _finite(t1)):
        return []
    phi = np.array([_phi_rms(session, t0, t1)])
    dc = np.array([float(np.mean(session.points["dc_V"]))])
    t = np.array([t_ref])
    f = np.array([float(a["resonance_Hz"])])
    sf = np.array([math.hypot(float(a.get("resonance_stderr_Hz", 0.0)), SWEEP_FLOOR_HZ)])
    out = [DataSet("f_sweep", name, t, phi, dc, f, sf)]
    if _finite(a.get("q")) and _finite(a.get("q_stderr")):
        q = float(a["q"])
        sq = math.hypot(float(a["q_stderr"]), SWEEP_Q_FLOOR * q)
        out.append(DataSet("q", name, t, phi, dc, np.array([q]), np.array([sq])))
    return out


def _finite(v: object) -> bool:
    return isinstance(v, int | float) and math.isfinite(v)
