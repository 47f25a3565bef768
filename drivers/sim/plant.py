"""The virtual bench's physics: one plant shared by every simulated instrument.

AO volts → TREK amplifier (gain, output range, large-signal bandwidth, slew and current
limit into the actuator's stretch-dependent capacitance) → actuator (any `ActuatorModel`,
default the full model, plus an added viscous damping ratio) → Keyence laser (analog
scaling, noise, quantisation, range and alarm behaviour) → AI volts; the amplifier's
voltage and current monitors come back with noise. `Plant.process` takes one block of AO
samples and returns the matching block of AI samples: sample k of the output belongs to
the same clock edge as sample k of the input (the voltage steps at the edge, the reading
is taken at the edge, after it).

Time stepping (docs/virtual-bench.md has the derivation). The equation of motion
λ̈ + 2ζ_d ω_n λ̇ + g(λ, Φ, ζ) = 0 is split about the operating point λ_op (the equilibrium
at the block's mean voltage, found by Newton from the previous one) into an LTI part,
ẍ + 2ζ_d ω_n ẋ + ω_n² x = F, x = λ − λ_op, and the remainder F = ω_n² x − g(λ_op + x, Φ, ζ).
The LTI part is discretised exactly (modal form, first-order hold on F), so the
resonance and the damping carry no step-size error whatever ω·dt is (ω·dt = 0.076 at
20 kS/s). The remainder — the parametric stiffness change c·(Φ² − Φ_op²), the Gent
nonlinearity and the dashpot — is found by Picard iteration over the whole block, vectorised
over time (one complex first-order recurrence in `scipy.signal.lfilter` per sweep). On a
finite block this iteration converges like the exponential series; a block that does not
converge is halved. The first-order hold costs a relative error of about (ω_F·dt)²/12 on the
remainder only (2e-3 at 2f = 484 Hz and 20 kS/s).

ω_n in the damping term is the small-signal angular frequency √(∂g/∂λ) at the present
operating point (or, if `damping_reference_dc_V` is set, fixed at the equilibrium of that
bias); it is held per internal block of at most `max_block` samples.

Truth. The plant logs its dashpot state ζ at the end of every internal block and knows its
injected faults, so `true_resonance_Hz(t, dc_V, ac_V)` answers what the actuator's resonance
was at plant time t for that drive: "small-signal" (√(∂g/∂λ) at the equilibrium for Φ_DC and
ζ(t), the AC → 0 limit) or "phase" (the default: the frequency at which the periodic response
to Φ_DC + Φ_AC sin ωt is in quadrature with the drive, `models.phase_resonance`, i.e. what a
−90° phase-locked loop settles on; docs/decisions/0013-resonance-tracking.md says why).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from scipy.signal import lfilter

from labrig.drivers.keyence import LaserAnalog
from labrig.drivers.sim.faults import DAQ_FAULTS, FaultSchedule, ScheduledFault
from labrig.drivers.sim.truth_log import TruthLog, TruthLogError
from labrig.drivers.trek import TrekAmplifier, TrekSpec
from labrig.models import (
    ActuatorModel,
    ActuatorParams,
    FullModel,
    ModelError,
    equilibrium,
    small_signal,
)
from labrig.models.protocol import Float

if TYPE_CHECKING:
    from labrig.models.phase_resonance import PhaseResonance

ALARM_MODES = ("level", "hold")
#: What `Plant.true_resonance_Hz` can answer.
TRUTH_DEFINITIONS = ("phase", "small-signal")


class PlantError(RuntimeError):
    """The simulated actuator left the physics the model can answer (e.g. Gent locking)."""


def actuator_capacitance_F(params: ActuatorParams, stretch: float | np.ndarray) -> np.ndarray:
    """Capacitance of the actuator's films at axial stretch λ1 (λ2 = λ2p held by the spring).

    C = ε·A/t with the stretched electrode area A = films·L1·L2·λ1·λ2 and the stretched
    thickness t = L3·λ3 = L3/(λ1·λ2) (incompressible): C = ε·films·L1·L2·(λ1·λ2)²/L3. The
    films are in parallel. About 17 nF for the paper's actuator at 2150 V.
    """
    lam12 = np.asarray(stretch, dtype=float) * params.lambda2_pre
    return (
        params.permittivity_F_per_m * params.films * params.L1_m * params.L2_m * lam12**2
    ) / params.L3_m


def _default_amplifier() -> TrekAmplifier:
    return TrekAmplifier(TrekSpec.preset("20/20C"))


@dataclass(frozen=True)
class PlantConfig:
    """Everything the plant needs besides the actuator; defaults suit the paper's actuator.

    Values marked [R] in docs/hardware.md come in through `amplifier` and `laser` (built
    from configuration); the defaults here are the unverified ones.
    """

    #: added viscous damping ratio ζ_d (the paper's bench is "severely damped"; fit it).
    damping_ratio: float = 0.05
    #: None: ω_n of the damping tracks the operating point; a voltage: fixed at that bias.
    damping_reference_dc_V: float | None = None
    #: integrate the viscous branch ζ (creep, τv ≈ 50 s); False freezes ζ at its start value.
    dashpot_creep: bool = True
    #: dashpot state at t = 0; None: the model's `zeta_default` (relaxed at the pre-stretch,
    #: the convention of models.statics), so the actuator creeps slowly even at 0 V.
    initial_zeta: float | None = None
    amplifier: TrekAmplifier = field(default_factory=_default_amplifier)
    #: one-pole low-pass at the amplifier's large-signal bandwidth.
    amplifier_bandwidth: bool = True
    #: amplifier output noise, V rms, white at the sample rate (drives the actuator too).
    output_noise_V: float = 0.0
    #: cable plus amplifier output capacitance in parallel with the actuator.
    parasitic_capacitance_F: float = 150e-12
    laser: LaserAnalog = field(default_factory=LaserAnalog)
    #: what the laser reads at the actuator's 0 V equilibrium (the sim's zero).
    laser_standoff_m: float = 0.0
    #: on alarm the controller drives `laser_alarm_output_V` ("level") or holds ("hold").
    laser_alarm_mode: str = "level"
    laser_alarm_output_V: float = 10.8  # [R]
    #: the analog output saturates here (beyond the measuring range).
    laser_saturation_V: float = 10.0
    #: displacement noise of the sensor, m rms (LK-G400 repeatability 2 µm [R]).
    laser_noise_m: float = 0.5e-6
    #: the laser's calibration error: its analog output reads the displacement times
    #: (1 + this) against the bench file's `mm_per_V` (0: exact; a real laser's scaling is
    #: known only to its calibration).
    laser_scale_error: float = 0.0
    #: step of the controller's analog output (0: continuous).
    laser_quantum_V: float = 0.0
    #: noise at the amplifier's monitor outputs, V rms.
    monitor_noise_V: float = 0.5e-3
    #: monitors saturate at ±this.
    monitor_saturation_V: float = 10.0
    #: the DAQ's input step, applied to every output (16 bit over ±10 V); 0 disables.
    ai_quantum_V: float = 20.0 / 65536
    #: offset the "monitor-offset" fault adds to the HV monitor.
    monitor_fault_offset_V: float = 0.5
    #: how long an "overcurrent" (breakdown) fault shorts the film.
    breakdown_duration_s: float = 1e-3
    #: the "laser-dim" fault scales the displacement signal by this (noise unchanged).
    laser_dim_factor: float = 0.5
    #: the "resonance-jump" fault steps the small-signal resonance by this (a stiffness step).
    jump_fault_Hz: float = 8.0
    seed: int = 0
    #: internal step block, samples; blocks that do not converge are halved.
    max_block: int = 1024
    #: Picard convergence on the stretch (1e-9 ≈ 14 pm at the free end).
    solver_tolerance: float = 1e-9

    def __post_init__(self) -> None:
        if not 0 <= self.damping_ratio < 1:
            raise ValueError(
                f"damping ratio {self.damping_ratio!r} must be in [0, 1) (underdamped)"
            )
        if self.laser_alarm_mode not in ALARM_MODES:
            raise ValueError(
                f"laser alarm mode {self.laser_alarm_mode!r}: choose one of {ALARM_MODES}"
            )
        for name in (
            "output_noise_V",
            "parasitic_capacitance_F",
            "laser_noise_m",
            "laser_quantum_V",
            "monitor_noise_V",
            "ai_quantum_V",
        ):
            if not getattr(self, name) >= 0:
                raise ValueError(f"plant config: {name} = {getattr(self, name)!r} must be >= 0")
        if not self.breakdown_duration_s > 0:
            raise ValueError("plant config: breakdown_duration_s must be > 0")
        if not abs(self.laser_scale_error) < 0.5:
            raise ValueError(
                f"plant config: laser_scale_error = {self.laser_scale_error!r} must be in "
                "(-0.5, 0.5)"
            )
        if not 0 < self.laser_dim_factor <= 1:
            raise ValueError(
                f"plant config: laser_dim_factor = {self.laser_dim_factor!r} must be in (0, 1]"
            )
        if not math.isfinite(self.jump_fault_Hz):
            raise ValueError("plant config: jump_fault_Hz must be a finite number")
        if self.max_block < 8:
            raise ValueError("plant config: max_block must be >= 8 samples")
        if not self.solver_tolerance > 0:
            raise ValueError("plant config: solver_tolerance must be > 0")


@dataclass(frozen=True)
class PlantState:
    """A snapshot of the plant after the last processed sample."""

    time_s: float
    stretch: float
    stretch_rate_per_s: float
    zeta: float
    hv_V: float
    current_A: float
    capacitance_F: float
    displacement_m: float


@dataclass(frozen=True)
class _Modal:
    """Exact first-order-hold discretisation of ẍ + c ẋ + k x = F, in modal form.

    With the poles p, p̄ = −c/2 ± iω_d (underdamped), x = 2 Re q, ẋ = 2 Re(p q) and
    q̇ = p q + F/(p − p̄). For F linear over a step of length dt and z = p·dt:
    q₊ = e^z q + dt/(p − p̄)·[(φ1 − φ2) F₀ + φ2 F₁], φ1 = (e^z − 1)/z, φ2 = (e^z − 1 − z)/z².
    """

    p: complex
    mu: complex  # e^{p dt}
    beta0: complex  # weight of F at the start of a step
    beta1: complex  # weight of F at the end of a step

    @classmethod
    def build(cls, k: float, c: float, dt: float) -> _Modal:
        omega_d_sq = k - 0.25 * c * c
        if not omega_d_sq > 0:
            raise PlantError(
                f"virtual bench: stiffness {k:.4g} s⁻² with damping {c:.4g} s⁻¹ "
                "is not an underdamped oscillator"
            )
        p = complex(-0.5 * c, math.sqrt(omega_d_sq))
        z = p * dt
        if abs(z) < 0.1:
            terms = [z**j for j in range(12)]
            phi1 = sum(t / math.factorial(j + 1) for j, t in enumerate(terms))
            phi2 = sum(t / math.factorial(j + 2) for j, t in enumerate(terms))
        else:
            ez = complex(np.exp(z))
            phi1 = (ez - 1.0) / z
            phi2 = (ez - 1.0 - z) / (z * z)
        gamma = dt / (2j * p.imag)
        return cls(p=p, mu=complex(np.exp(z)), beta0=gamma * (phi1 - phi2), beta1=gamma * phi2)

    def modal_state(self, x: float, v: float) -> complex:
        """q with x = 2 Re q and v = 2 Re(p q)."""
        a = 0.5 * x
        return complex(a, (self.p.real * a - 0.5 * v) / self.p.imag)


class _NotConverged(Exception):
    pass


class _StiffnessStep:
    """The actuator with an added linear stiffness Δ about λ_ref (the "resonance-jump"
    fault): g + Δ·(λ − λ_ref), so the position at the onset stays and ω² rises by Δ."""

    def __init__(self, base: ActuatorModel, delta_per_s2: float, lam_ref: float) -> None:
        self.base, self.delta, self.lam_ref = base, delta_per_s2, lam_ref
        self.name, self.params, self.zeta_default = base.name, base.params, base.zeta_default

    def accel(self, lam: Float, phi_V: Float, zeta: Float | None = None) -> Float:
        return self.base.accel(lam, phi_V, zeta) + self.delta * (lam - self.lam_ref)

    def daccel(self, lam: Float, phi_V: Float, zeta: Float | None = None) -> Float:
        return self.base.daccel(lam, phi_V, zeta) + self.delta

    def dashpot_rate(self, lam: Float, zeta: Float) -> Float:
        return self.base.dashpot_rate(lam, zeta)

    def stretch_domain(self, zeta: float | None = None) -> tuple[float, float]:
        return self.base.stretch_domain(zeta)

    def valid_range(self) -> tuple[float, float]:
        return self.base.valid_range()


@dataclass(frozen=True)
class _Jump:
    """A resonance jump that has begun: when, until when, and the stepped model."""

    at_s: float
    end_s: float
    model: _StiffnessStep


class Plant:
    """Amplifier → actuator → laser, stepped block by block on the sample clock.

    One owner thread calls `process`; the plant holds no global state, so several plants
    (one per simulated bench) can live in one process.
    """

    outputs: tuple[str, ...] = ("laser", "hv_monitor", "current_monitor")

    def __init__(
        self,
        config: PlantConfig,
        params: ActuatorParams,
        sample_rate_Hz: float,
        model: ActuatorModel | None = None,
    ) -> None:
        if not (math.isfinite(sample_rate_Hz) and sample_rate_Hz > 0):
            raise ValueError(f"plant sample rate {sample_rate_Hz!r} Hz must be > 0")
        self.config = config
        self.params = params
        self.sample_rate_Hz = float(sample_rate_Hz)
        self.model: ActuatorModel = FullModel(params) if model is None else model
        self._active_model: ActuatorModel = self.model  # the model of the present block
        self._phase_truth: PhaseResonance | None = None  # built on first use (harmonic balance)
        self._dt = 1.0 / self.sample_rate_Hz
        self._faults = FaultSchedule()
        self._zeta0 = float(
            self.model.zeta_default if config.initial_zeta is None else config.initial_zeta
        )
        try:
            rest = equilibrium(self.model, 0.0, self._zeta0)
        except ModelError as exc:
            raise PlantError(
                f"virtual bench: the actuator has no rest state at 0 V ({exc})"
            ) from None
        #: the laser's zero: the 0 V equilibrium stretch at the relaxed dashpot.
        self.zero_stretch = rest.stretch
        self._damping_omega: float | None = None
        if config.damping_reference_dc_V is not None:
            try:
                ref = equilibrium(self.model, config.damping_reference_dc_V, self._zeta0)
            except ModelError as exc:
                raise PlantError(f"virtual bench: damping reference bias: {exc}") from None
            self._damping_omega = math.sqrt(ref.stiffness_per_s2)
        spec = config.amplifier.spec
        self._bw_alpha = (
            math.exp(-2 * math.pi * spec.bandwidth_hz * self._dt)
            if config.amplifier_bandwidth
            else 0.0
        )
        self.reset()

    # -- state ------------------------------------------------------------------------
    def reset(self) -> None:
        """Back to t = 0, at rest at the 0 V equilibrium, no faults, the noise re-seeded."""
        self._n = 0
        self._lam = self.zero_stretch
        self._vel = 0.0
        self._zeta = self._zeta0
        self._lam_op = self.zero_stretch
        self._hv = 0.0
        self._hv_filtered = 0.0
        self._charge = self._total_capacitance(self._lam) * 0.0
        self._current = 0.0
        self._laser_last_V = float(self.config.laser.volts_for_displacement(self._disp(self._lam)))
        self._faults.clear()
        self._rng = np.random.default_rng(self.config.seed)
        self._active_model = self.model
        self._jumps: list[_Jump] = []
        self._truth = TruthLog(0.0, self._zeta0)  # plant time and ζ after each block
        self.hv_enabled = True  # the amplifier's interlock / HV-enable input (closed)

    def set_hv_enable(self, enabled: bool) -> None:
        """The amplifier's interlock / HV-enable input, from the next sample on.

        Open (False): the output is disabled and drives 0 V, discharging the film at the
        current limit, exactly as the injected interlock-open fault does. A bench wires it
        to a watchdog-guarded DO line (docs/first-bench.md §Dead-man)."""
        self.hv_enabled = bool(enabled)

    @property
    def time_s(self) -> float:
        """Time of the next sample to be processed (samples processed / sample rate)."""
        return self._n * self._dt

    @property
    def samples_processed(self) -> int:
        return self._n

    @property
    def state(self) -> PlantState:
        return PlantState(
            time_s=self.time_s,
            stretch=self._lam,
            stretch_rate_per_s=self._vel,
            zeta=self._zeta,
            hv_V=self._hv,
            current_A=self._current,
            capacitance_F=float(self._total_capacitance(self._lam)),
            displacement_m=float(self._disp(self._lam)),
        )

    def natural_frequency_Hz(self, dc_V: float, ac_V: float = 0.0) -> float:
        """The actuator's natural frequency of small vibrations now: √k/2π, with
        k = ∂g/∂λ about the equilibrium at `dc_V` and the dashpot in its present (crept)
        state; with an `ac_V` drive, k averaged over the drive's period (its mean square
        softens the film: −0.0075 Hz at 150 V). Read-only, the oracle fits are held to
        (benchmarks/coverage.py); the added viscous damping does not enter it."""
        try:
            eq = equilibrium(self.model, float(dc_V), self._zeta)
        except ModelError as exc:
            raise PlantError(f"virtual bench: no equilibrium at {dc_V:.0f} V ({exc})") from None
        k = eq.stiffness_per_s2
        if ac_V:
            phase = np.linspace(0.0, 2.0 * math.pi, 32, endpoint=False)
            volts = float(dc_V) + float(ac_V) * np.sin(phase)
            stretch = np.full(phase.shape, eq.stretch)
            k = float(np.mean(self.model.daccel(stretch, volts, self._zeta)))
        return math.sqrt(k) / (2.0 * math.pi)

    def capacitance_F(self, stretch: float | np.ndarray) -> np.ndarray:
        """Actuator plus parasitic capacitance at a stretch."""
        return self._total_capacitance(stretch)

    # -- faults -----------------------------------------------------------------------
    def inject(self, fault: str, at_s: float, duration_s: float | None = None) -> ScheduledFault:
        """Schedule a fault from `at_s` on (for `duration_s`; default for ever, or the
        configured breakdown duration for "overcurrent")."""
        if duration_s is None:
            duration_s = self.config.breakdown_duration_s if fault == "overcurrent" else math.inf
        return self._faults.add(fault, at_s, duration_s)

    @property
    def faults(self) -> tuple[ScheduledFault, ...]:
        return self._faults.faults

    def pending_daq_fault(self, t_s: float, kinds: tuple[str, ...] = DAQ_FAULTS) -> str | None:
        """The DAQ fault (buffer-overrun, output-underrun, device-missing, driver-missing)
        due at `t_s`, for the DAQ backend to raise; the one-shot ones are then cleared."""
        return self._faults.pending_daq_fault(t_s, kinds)

    # -- the block step ---------------------------------------------------------------
    def process(self, ao_V: np.ndarray) -> np.ndarray:
        """AO0 volts (1-D block) → AI volts, shape (3, n), in `outputs` order."""
        ao = np.asarray(ao_V, dtype=float)
        if ao.ndim != 1:
            raise ValueError(f"plant input must be a 1-D block of AO volts, got shape {ao.shape}")
        if not np.all(np.isfinite(ao)):
            raise ValueError("plant input holds NaN or inf")
        n = ao.size
        out = np.empty((3, n))
        cuts = self._jump_cuts(n)
        start = 0
        while start < n:
            stop = min([n, start + self.config.max_block] + [c for c in cuts if c > start])
            out[:, start:stop] = self._process_block(ao[start:stop])
            start = stop
        return out

    def _jump_cuts(self, n: int) -> list[int]:
        """Offsets in the next n samples where a resonance jump begins or ends: internal
        blocks are cut there, so each is wholly before or after."""
        cuts = []
        for f in self._faults.faults:
            if f.name != "resonance-jump":
                continue
            for edge in (f.at_s, f.end_s):
                if math.isfinite(edge):
                    k = math.ceil(edge * self.sample_rate_Hz - 1e-9) - self._n
                    if 0 < k < n:
                        cuts.append(k)
        return cuts

    def _process_block(self, ao: np.ndarray) -> np.ndarray:
        cfg = self.config
        n = ao.size
        t = (self._n + np.arange(n)) * self._dt
        faulty = self._faults.any_plant_fault_between(t[0], t[-1])

        def active(name: str) -> np.ndarray | None:
            if not faulty:
                return None
            mask = self._faults.active(name, t)
            return mask if mask.any() else None

        self._active_model = self._model_for_block(t[0], ao)
        interlock = active("interlock-open")
        if not self.hv_enabled:
            interlock = np.ones(n, dtype=bool)
        breakdown = active("overcurrent")
        limit_A = cfg.amplifier.spec.current_peak_A
        noise = self._rng.normal(0.0, cfg.output_noise_V, n) if cfg.output_noise_V > 0 else None
        cap = np.full(n, float(self._total_capacitance(self._lam)))
        # The current limit acts on I = d(C·V)/dt, and C follows the stretch the voltage
        # causes: when the limit binds, refine C from the computed stretch and redo the block.
        for _ in range(3):
            hv, hv_filtered, limited = self._amplifier(ao, interlock, breakdown, cap)
            if noise is not None:
                hv = hv + noise
            lam, zeta, vel_end = self._mechanics(np.concatenate(([self._hv], hv)))
            cap = self._total_capacitance(lam)
            charge = cap * hv
            current = np.diff(np.concatenate(([self._charge], charge))) * self.sample_rate_Hz
            if not limited:
                break
            if breakdown is not None:
                current[breakdown] = 0.0
            if np.max(np.abs(current)) <= limit_A * 1.001:
                break
        if breakdown is not None:
            sign = np.where(self._hv_target(ao) >= 0, 1.0, -1.0)
            current[breakdown] = limit_A * sign[breakdown]

        laser_V = self._laser(
            lam, active("laser-alarm"), active("laser-out-of-range"), active("laser-dim")
        )
        amp = cfg.amplifier
        hv_mon = np.asarray(amp.monitor_for_hv(hv))
        offset = active("monitor-offset")
        if offset is not None:
            hv_mon = hv_mon + np.where(offset, cfg.monitor_fault_offset_V, 0.0)
        cur_mon = np.asarray(amp.monitor_for_current(current))
        if cfg.monitor_noise_V > 0:
            hv_mon = hv_mon + self._rng.normal(0.0, cfg.monitor_noise_V, n)
            cur_mon = cur_mon + self._rng.normal(0.0, cfg.monitor_noise_V, n)
        sat = cfg.monitor_saturation_V
        out = np.stack((laser_V, np.clip(hv_mon, -sat, sat), np.clip(cur_mon, -sat, sat)))
        if cfg.ai_quantum_V > 0:
            out = np.round(out / cfg.ai_quantum_V) * cfg.ai_quantum_V

        self._n += n
        self._lam, self._vel, self._zeta = float(lam[-1]), vel_end, float(zeta[-1])
        self._hv, self._hv_filtered = float(hv[-1]), hv_filtered
        self._charge = float(charge[-1])
        self._current = float(current[-1])
        self._truth.append(self.time_s, self._zeta)
        return out

    def _model_for_block(self, t0_s: float, ao: np.ndarray) -> ActuatorModel:
        """The base model, or the stepped one while a resonance jump is active (the step is
        sized at its onset, from the operating point then)."""
        for jump in self._jumps:
            if jump.at_s <= t0_s < jump.end_s:
                return jump.model
        for f in self._faults.faults:
            if f.name == "resonance-jump" and f.at_s <= t0_s < f.end_s:
                phi = float(np.mean(self._hv_target(ao)))
                k0 = float(self.model.daccel(self._lam_op, phi, self._zeta))
                omega0 = math.sqrt(max(k0, 0.0))
                delta = (omega0 + 2.0 * math.pi * self.config.jump_fault_Hz) ** 2 - k0
                step = _StiffnessStep(self.model, delta, self._lam_op)
                self._jumps.append(_Jump(f.at_s, f.end_s, step))
                return step
        return self.model

    # -- truth ----------------------------------------------------------------------------
    def zeta_at(self, t_s: float | np.ndarray) -> np.ndarray:
        """The dashpot state ζ at plant times `t_s` (interpolated between internal blocks)."""
        try:
            return self._truth.zeta_at(t_s)
        except TruthLogError as exc:
            raise PlantError(str(exc)) from None

    def model_at(self, t_s: float) -> ActuatorModel:
        """The actuator as it was at plant time `t_s` (the stepped model during a jump)."""
        for jump in self._jumps:
            if jump.at_s <= t_s < jump.end_s:
                return jump.model
        return self.model

    def true_resonance_Hz(
        self, t_s: float, dc_V: float, ac_V: float = 0.0, definition: str = "phase"
    ) -> float:
        """The actuator's resonance at plant time `t_s` for the drive Φ_DC + Φ_AC sin ωt.

        "phase": where the periodic response is in quadrature with the drive (what a −90°
        loop measures; the backbone at the drive's amplitude); "small-signal": the AC → 0
        limit, √(∂g/∂λ)/2π at the equilibrium. Both at the dashpot state ζ(t) and with any
        resonance jump active at t. Only for times already simulated.
        """
        if definition not in TRUTH_DEFINITIONS:
            raise ValueError(f"truth {definition!r}: choose one of {TRUTH_DEFINITIONS}")
        if not 0.0 <= t_s <= self.time_s:
            raise ValueError(
                f"truth at t = {t_s!r} s: only 0 … {self.time_s:.4g} s have been simulated"
            )
        model, zeta = self.model_at(t_s), float(self.zeta_at(t_s))
        if definition == "small-signal" or ac_V == 0.0:
            return small_signal(model, dc_V, zeta=zeta).frequency_hz
        if self._phase_truth is None:
            from labrig.models.phase_resonance import PhaseResonance  # only the truth needs it

            self._phase_truth = PhaseResonance()
        return self._phase_truth(model, dc_V, ac_V, self._damping_ratio_at(model, dc_V, zeta), zeta)

    def true_resonance_series(
        self,
        t_s: np.ndarray,
        dc_V: np.ndarray,
        ac_V: np.ndarray,
        definition: str = "phase",
        every_s: float = 0.5,
    ) -> np.ndarray:
        """`true_resonance_Hz` along a record (times in order). The small-signal part is
        exact at every time; the drive's share (phase − small-signal, smooth in Φ_DC, Φ_AC
        and ζ) is evaluated every `every_s` and at the edges of resonance jumps, and
        interpolated in between (its change over 0.5 s is below 1e-4 Hz on a 20 V/s ramp)."""
        t = np.asarray(t_s, dtype=float)
        dc, ac = np.asarray(dc_V, dtype=float), np.asarray(ac_V, dtype=float)
        small = np.array(
            [
                self.true_resonance_Hz(ti, vi, 0.0, "small-signal")
                for ti, vi in zip(t, dc, strict=True)
            ]
        )
        if definition == "small-signal" or t.size == 0:
            return small
        nodes = set(np.arange(t[0], t[-1], every_s).tolist()) | {float(t[-1])}
        for jump in self._jumps:
            for edge in (jump.at_s, jump.end_s):
                nodes |= {edge - 1e-6, edge + 1e-6}
        grid = np.array(sorted(x for x in nodes if t[0] <= x <= t[-1]))
        share = []
        for x in grid:
            d, a = float(np.interp(x, t, dc)), float(np.interp(x, t, ac))
            share.append(
                self.true_resonance_Hz(x, d, a, definition)
                - self.true_resonance_Hz(x, d, 0.0, "small-signal")
            )
        return small + np.interp(t, grid, share)

    def _damping_ratio_at(self, model: ActuatorModel, dc_V: float, zeta: float) -> float:
        """ζ_d relative to the operating point's ω_n (the plant's damping coefficient is
        2ζ_d·ω with ω the operating point's, or the reference bias's when configured)."""
        ratio = self.config.damping_ratio
        if self._damping_omega is None:
            return ratio
        omega = math.sqrt(equilibrium(model, dc_V, zeta).stiffness_per_s2)
        return ratio * self._damping_omega / omega

    # -- amplifier --------------------------------------------------------------------
    def _hv_target(self, ao: np.ndarray) -> np.ndarray:
        spec = self.config.amplifier.spec
        return np.clip(ao * spec.gain_V_per_V, -spec.output_max_V, spec.output_max_V)

    def _amplifier(
        self,
        ao: np.ndarray,
        interlock: np.ndarray | None,
        breakdown: np.ndarray | None,
        cap_F: np.ndarray,
    ) -> tuple[np.ndarray, float, bool]:
        """Output volts: gain, range, bandwidth, then the slew and current limits.

        The current limit keeps |C_k V_k − C_{k−1} V_{k−1}| ≤ I_peak·dt with C_k the load
        at each sample (`cap_F`, an estimate the caller refines). An open interlock drives
        0 V; a breakdown shorts the output to 0 V for its duration. Returns the output, the
        bandwidth filter's state and whether a limit (or the short) acted.
        """
        spec = self.config.amplifier.spec
        dt = self._dt
        target = self._hv_target(ao)
        if interlock is not None:
            target = np.where(interlock, 0.0, target)
        a = self._bw_alpha
        if a > 0:
            filtered, _ = lfilter([1.0 - a], [1.0, -a], target, zi=[a * self._hv_filtered])
        else:
            filtered = target
        filtered_end = float(filtered[-1])
        slew_step = spec.slew_V_per_s * dt
        charge_step = spec.current_peak_A * dt
        steps = np.diff(np.concatenate(([self._hv], filtered)))
        charges = np.diff(np.concatenate(([self._charge], cap_F * filtered)))
        if (
            breakdown is None
            and np.max(np.abs(steps)) <= slew_step
            and np.max(np.abs(charges)) <= charge_step
        ):
            return filtered, filtered_end, False
        # Slow path, rare: a sequential limiter on charge and voltage (and the short).
        out = np.empty(ao.size)
        v_prev, q_prev = self._hv, self._charge
        short = breakdown if breakdown is not None else np.zeros(ao.size, dtype=bool)
        for k in range(ao.size):
            if short[k]:
                v_prev = 0.0
            else:
                c = cap_F[k]
                lo = max(v_prev - slew_step, (q_prev - charge_step) / c)
                hi = min(v_prev + slew_step, (q_prev + charge_step) / c)
                v_prev = min(max(filtered[k], lo), hi)
            q_prev = cap_F[k] * v_prev
            out[k] = v_prev
        return out, filtered_end, True

    # -- actuator ---------------------------------------------------------------------
    def _operating_point(self, phi_V: float, zeta: float) -> tuple[float, float]:
        """(λ_op, ∂g/∂λ there): the equilibrium at `phi_V`, by Newton from the last one."""
        model = self._active_model
        lam = self._lam_op
        for _ in range(40):
            g = float(model.accel(lam, phi_V, zeta))
            k = float(model.daccel(lam, phi_V, zeta))
            if not k > 0:
                break
            step = g / k
            lam -= step
            if abs(step) < 1e-13 * lam:
                k = float(model.daccel(lam, phi_V, zeta))
                if k > 0:
                    self._lam_op = lam
                    return lam, k
                break
        try:
            eq = equilibrium(model, phi_V, zeta)
        except ModelError as exc:
            raise PlantError(
                f"virtual bench at t = {self.time_s:.4f} s: no stable operating point at "
                f"{phi_V:.0f} V ({exc})"
            ) from None
        self._lam_op = eq.stretch
        return eq.stretch, eq.stiffness_per_s2

    def _mechanics(self, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """Stretch and dashpot at each new sample, and the final stretch rate.

        `phi` holds the voltage at the start (the last processed sample) and at each new one.
        Blocks whose Picard iteration does not converge are halved.
        """
        try:
            return self._mechanics_block(phi, self._lam, self._vel, self._zeta)
        except _NotConverged:
            pass
        # Split: solve the halves in turn from the running state.
        n = phi.size - 1
        if n <= 8:
            raise PlantError(
                f"virtual bench at t = {self.time_s:.4f} s: the actuator model does not converge "
                f"at stretch {self._lam:.4g}, {phi[-1]:.0f} V (near its stretch limit "
                f"{self.model.stretch_domain(self._zeta)[1]:.4g}?): lower the voltage"
            )
        half = n // 2
        saved = (self._lam, self._vel, self._zeta)
        lam_a, zeta_a, vel_a = self._mechanics(phi[: half + 1])
        self._lam, self._vel, self._zeta = float(lam_a[-1]), vel_a, float(zeta_a[-1])
        try:
            lam_b, zeta_b, vel_b = self._mechanics(phi[half:])
        finally:
            self._lam, self._vel, self._zeta = saved
        return np.concatenate((lam_a, lam_b)), np.concatenate((zeta_a, zeta_b)), vel_b

    def _mechanics_block(
        self, phi: np.ndarray, lam0: float, vel0: float, zeta0: float
    ) -> tuple[np.ndarray, np.ndarray, float]:
        cfg = self.config
        model = self._active_model
        dt = self._dt
        lam_op, k_op = self._operating_point(float(np.mean(phi[1:])), zeta0)
        omega_d = self._damping_omega if self._damping_omega is not None else math.sqrt(k_op)
        modal = _Modal.build(k_op, 2.0 * cfg.damping_ratio * omega_d, dt)
        q0 = modal.modal_state(lam0 - lam_op, vel0)
        lo, hi = model.stretch_domain(zeta0)
        creep = cfg.dashpot_creep
        n = phi.size - 1
        x = np.full(n + 1, lam0 - lam_op)
        zeta = np.full(n + 1, zeta0)
        a_coef = np.array([1.0, -modal.mu])
        zi = np.array([modal.mu * q0])
        last_delta = math.inf
        growth = 0
        for _ in range(60):
            lam = lam_op + x
            if not (lam.min() > lo and lam.max() < hi):
                raise _NotConverged
            force = k_op * x - model.accel(lam, phi, zeta)
            drive = modal.beta0 * force[:-1] + modal.beta1 * force[1:]
            q, _ = lfilter([1.0], a_coef, drive, zi=zi)
            x_new = 2.0 * q.real
            delta = float(np.max(np.abs(x_new - x[1:])))
            x[1:] = x_new
            if creep:
                rate = model.dashpot_rate(lam, zeta)
                zeta[1:] = zeta0 + np.cumsum(0.5 * (rate[:-1] + rate[1:])) * dt
            if not math.isfinite(delta):
                raise _NotConverged
            if delta <= cfg.solver_tolerance:
                vel_end = float(2.0 * (modal.p * q[-1]).real)
                return lam_op + x[1:], zeta[1:], vel_end
            growth = growth + 1 if delta > 0.5 * last_delta else 0
            if growth >= 4:
                raise _NotConverged
            last_delta = delta
        raise _NotConverged

    # -- laser ------------------------------------------------------------------------
    def _disp(self, lam: float | np.ndarray) -> np.ndarray:
        """Free-end displacement from the 0 V equilibrium plus the configured standoff."""
        return (
            self.params.L1_m * (np.asarray(lam) - self.zero_stretch) + self.config.laser_standoff_m
        )

    def _laser(
        self,
        lam: np.ndarray,
        alarm: np.ndarray | None,
        out_of_range: np.ndarray | None,
        dim: np.ndarray | None = None,
    ) -> np.ndarray:
        cfg = self.config
        disp = self._disp(lam) * (1.0 + cfg.laser_scale_error)
        if dim is not None:
            disp = np.where(dim, disp * cfg.laser_dim_factor, disp)
        if cfg.laser_noise_m > 0:
            disp = disp + self._rng.normal(0.0, cfg.laser_noise_m, lam.size)
        volts = cfg.laser.volts_for_displacement(disp)
        if cfg.laser_quantum_V > 0:
            volts = np.round(volts / cfg.laser_quantum_V) * cfg.laser_quantum_V
        sat = cfg.laser_saturation_V
        if out_of_range is not None:
            volts = np.where(out_of_range, sat, volts)
        volts = np.clip(volts, -sat, sat)
        if alarm is not None:
            if cfg.laser_alarm_mode == "level":
                volts = np.where(alarm, cfg.laser_alarm_output_V, volts)
            else:
                volts = volts.copy()
                held = self._laser_last_V
                for k in range(volts.size):
                    if alarm[k]:
                        volts[k] = held
                    held = volts[k]
        self._laser_last_V = float(volts[-1])
        return volts

    def _total_capacitance(self, lam: float | np.ndarray) -> np.ndarray:
        return actuator_capacitance_F(self.params, lam) + self.config.parasitic_capacitance_F
