"""A fit problem from files: the start actuator, the sessions' data sets, the free names.

Refuses, in one line each (ConfigError, exit 2): a session without any quantity the model
predicts, a start file whose geometry, pre-stretch, spring or mass contradicts the film the
sessions recorded (unless that value is free), and sessions recorded with different films.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from labrig.identify.datasets import SessionData, read_session, session_files
from labrig.identify.fit import FitResult, fit_film
from labrig.identify.parameters import PARAMETERS, Film
from labrig.identify.published import read_published
from labrig.identify.sweep_curves import with_curves
from labrig.models import ActuatorParams, ConfigError, load_actuator
from labrig.models.config_reader import ConfigReader

#: Start damping ratio where neither the option nor the start file gives one.
DEFAULT_DAMPING = 0.05
#: What a user measures with calipers and a scale: must agree with the sessions' film.
MEASURED = (
    "L1_m", "L3_m", "spring_radius_m", "turns", "films", "L2_given_m", "lambda1_pre",
    "lambda2_pre", "spring_stiffness_N_per_m", "spring_free_length_m", "actuator_mass_kg",
    "density_kg_per_m3",
)


@dataclass(frozen=True)
class FitProblem:
    start: Film
    free: tuple[str, ...]
    files: list[Path]  # every file the fit reads (CSVs, sessions with data)
    sessions: list[SessionData]
    #: sessions of a campaign folder without any quantity the model predicts: (file, why)
    skipped: tuple[tuple[Path, str], ...] = ()

    def fit(self) -> FitResult:
        return fit_film(self.start, self.free, self.sessions)


def load_problem(
    start_path: Path,
    paths: list[str],
    free: tuple[str, ...],
    damping: float | None,
    series: str | None = None,
    curves: bool = True,
) -> FitProblem:
    """Sessions (files or campaign folders) and published-points CSVs (`series`: the rows
    whose series contains it) against the start actuator. `curves`: a sweep's whole
    response curve and its capacitance too (`labrig.identify.sweep_curves`), not only its
    f_r and Q."""
    params = load_actuator(start_path)
    start_damping = damping if damping is not None else fitted_damping(start_path)
    if not 0 < start_damping < 1:
        raise ConfigError(f"labrig model fit: --damping {start_damping!r}: must be in (0, 1)")
    csvs = [Path(p) for p in paths if str(p).endswith(".csv")]
    others = [p for p in paths if not str(p).endswith(".csv")]
    files = session_files(others) if others else []
    sessions = [read_published(c, params, series) for c in csvs]
    used: list[Path] = []
    skipped: list[tuple[Path, str]] = []
    for f, in_folder in files:
        s = read_session(f)
        if curves:
            s = with_curves(s)
        if not s.datasets:
            why = ("holds no quantity the model predicts (no locked tracking rows on a "
                   "steady voltage, no successful sweep fit)")
            if not in_folder:
                raise ConfigError(f"{f}: {why}")
            skipped.append((f, why))  # a campaign's failed sweep does not stop the fit
            continue
        _check_geometry(start_path, params, s, free)
        sessions.append(s)
        used.append(f)
    if not sessions:
        raise ConfigError(
            f"labrig model fit: none of the {len(files)} sessions holds a quantity the model "
            "predicts"
        )
    return FitProblem(
        Film(params, start_damping), free, csvs + used, sessions, tuple(skipped)
    )


def fitted_damping(path: Path) -> float:
    """The start file's `[fit] damping_ratio` (a fitted film's), else `DEFAULT_DAMPING`."""
    doc = ConfigReader.open(path)
    if doc.has("fit"):
        value = doc.mapping("fit").get("damping_ratio")
        if isinstance(value, int | float):
            return float(value)
    return DEFAULT_DAMPING


def _check_geometry(
    start_path: Path, start: ActuatorParams, session: SessionData, free: tuple[str, ...]
) -> None:
    freed = {PARAMETERS[n].field for n in free}
    for name in MEASURED:
        if name in freed:
            continue
        a, b = getattr(start, name), getattr(session.actuator, name)
        if a != b:
            field = next((p for p in PARAMETERS.values() if p.field == name), None)
            key = f"{field.table}.{field.key}" if field else name
            raise ConfigError(
                f"{start_path}: {key} = {a!r} contradicts the film recorded with "
                f"{session.path} ({b!r}): the start file must describe the measured actuator "
                f"(or free the value: --free {field.name if field else name})"
            )

