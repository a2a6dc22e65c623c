"""Sweep files (TOML) -> a validated, typed :class:`SweepConfig`.

Every error is a :class:`ConfigError` with one line naming the file, the key, the value and what
is allowed (with a "did you mean" for unknown keys and fields). The layers below never see dicts or
strings: they get a :class:`~balloonjax.studies.sweep.SweepSpec`, risk limits and sensitivity settings.
"""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

import numpy as np

from balloonjax.errors import ConfigError
from balloonjax.io.config.assumptions import parse_assumptions
from balloonjax.io.config.calibration import parse_calibration
from balloonjax.io.config.fields import MAX_SCENARIOS, Src, check_keys, number
from balloonjax.io.config.grid import check_variants, wind_and_axes
from balloonjax.io.config.integration import parse_integration
from balloonjax.io.config.mechanism import parse_mechanism
from balloonjax.io.config.output import parse_output, parse_run
from balloonjax.io.config.risk import parse_risk
from balloonjax.io.config.sensitivity import parse_sensitivity
from balloonjax.io.config.site import parse_site
from balloonjax.io.config.stability import parse_stability
from balloonjax.io.config.system import build_params
from balloonjax.solve.equilibrium import windless_heights_m
from balloonjax.studies import site as site_study
from balloonjax.studies.assumptions import AssumptionsConfig
from balloonjax.studies.calibration import CalibrationConfig
from balloonjax.studies.mechanism import MechanismConfig
from balloonjax.studies.risk import RiskLimits
from balloonjax.studies.sensitivity import SensitivityConfig
from balloonjax.studies.site import SiteConfig
from balloonjax.studies.stability import StabilityConfig
from balloonjax.studies.sweep import MetricSettings, SweepSpec, bytes_per_scenario


@dataclasses.dataclass(frozen=True)
class SweepConfig:
    """A validated sweep file: what to run (``sweep``), how to judge it (``risk``), optional gradient
    settings (``sensitivity``), where results go and which scenarios the history plot shows
    (coordinates in the order of the axes)."""

    source: str
    text: str
    sweep: SweepSpec
    risk: RiskLimits
    out_dir: Path
    history_scenarios: tuple[tuple[float, ...], ...] = ()
    sensitivity: SensitivityConfig | None = None
    stability: StabilityConfig | None = None
    calibration: CalibrationConfig | None = None
    distributed: Cluster | None = None
    mechanism: MechanismConfig = MechanismConfig()
    assumptions: AssumptionsConfig | None = None
    site: SiteConfig | None = None  # [climate] / [fatigue]: what `balloonjax climate` weights the results with
    step_problem: str | None = None  # loaded for steady studies only: why its RK4 step cannot be taken (parse)

    def require_steps(self) -> None:
        """Refuse a run in time of a file loaded for steady studies whose step is past the RK4 limit."""
        if self.step_problem:
            raise ConfigError(self.step_problem)


@dataclasses.dataclass(frozen=True)
class Cluster:
    """Where a sweep's chunks run as Dask tasks: ``workers`` local processes (a ``LocalCluster``) or the
    existing cluster whose scheduler is at ``scheduler`` (docs/cluster.md)."""

    scheduler: str | None = None
    workers: int | None = None

    def __post_init__(self):
        if (self.scheduler is None) == (self.workers is None):
            raise ConfigError(
                f"distributed: scheduler = {self.scheduler!r}, workers = {self.workers!r}: give exactly one "
                "(a scheduler address such as tcp://host:8786, or a number of local worker processes)"
            )
        if self.workers is not None and (
            isinstance(self.workers, bool) or not isinstance(self.workers, int) or self.workers < 1
        ):
            raise ConfigError(f"distributed.workers = {self.workers!r}: must be an integer >= 1 (local processes)")
        if self.scheduler is not None and (not isinstance(self.scheduler, str) or not self.scheduler.strip()):
            raise ConfigError(f"distributed.scheduler = {self.scheduler!r}: must be an address such as tcp://host:8786")


# ---- schema ---------------------------------------------------------------------------------

_SECTIONS = {
    "system": {"preset", "segments", "knot_height_m", "balloon", "cable", "aero", "options"},
    "integration": {
        "dt_s",
        "duration_s",
        "output_dt_s",
        "unroll",
        "method",
        "tolerance",
        "newton_iterations",
        "jacobian_every",
    },
    "wind": {
        "kind",
        "speed_m_s",
        "ramp_s",
        "ramp_rate_m_s2",
        "vertical_m_s",
        "start_s",
        "smooth_ramp",
        "shear_exponent",
        "shear",
        "roughness_m",
        "gust",
        "turbulence",
    },
    "axes": None,  # any "section.field" path, checked against the parameters
    "metrics": {"steady_window_s", "settle_band", "snap_window_s", "snap_factor"},
    "risk": {f.name for f in dataclasses.fields(RiskLimits)},
    "output": {"dir", "history_scenarios"},
    "distributed": {"scheduler", "workers"},
    "run": {"chunk_size", "memory_budget_mb"},
    "sensitivity": {"params", "tornado_speeds_m_s", "smooth"},
    "stability": {f.name for f in dataclasses.fields(StabilityConfig)},
    "mechanism": {f.name for f in dataclasses.fields(MechanismConfig)},
    "assumptions": None,  # method, samples, seed and "section.field" = [low, high] or "documented"
    "climate": None,  # checked by io.config.site (docs/model.md §22)
    "fatigue": None,
    "calibration": {"free", "target", "series", "starts", "seed", "max_steps"},
}
_REQUIRED = {"system": {"preset"}}


def parse(
    data: dict, source: str = "<config>", text: str = "", base_dir: Path | None = None, *, steady_only: bool = False
) -> SweepConfig:
    """Validate a parsed TOML document into a SweepConfig. Not pure: it reads the files the document names
    (a calibration series' record, a climate's CSV of measured means, relative to ``base_dir``), and
    nothing else; it writes nothing. ``steady_only``: for
    the studies that take no time step (stability, sensitivity, a calibration without peak targets or
    series), an RK4 step past its stability limit is kept in ``step_problem`` instead of refused."""
    src = Src(source, steps=not steady_only)
    if not isinstance(data, dict):
        src.fail("<root>", data, "must be a TOML table")
    check_keys(src, data, set(_SECTIONS), "")
    for sec, t in data.items():
        if not isinstance(t, dict):
            src.fail(sec, t, "must be a table ([" + sec + "])")
        if _SECTIONS[sec] is not None:
            check_keys(src, t, _SECTIONS[sec], f"{sec}.")
    for sec, keys in _REQUIRED.items():
        for k in keys:
            if k not in data.get(sec, {}):
                src.fail(f"{sec}.{k}", None, "missing (required)")
    system, p = build_params(src, data["system"])
    sim = parse_integration(src, data, system, p)
    h0 = float(windless_heights_m(p)[-1])
    p, axes, wind = wind_and_axes(src, data, p, sim, h0)
    assume, axes, samples = None, axes, ()
    if "assumptions" in data:
        assume, axes, samples = parse_assumptions(src, data["assumptions"], p, axes, wind)
    n = int(np.prod([len(a.values) for a in axes]))
    if n > MAX_SCENARIOS:
        src.fail("axes", f"{n} scenarios", f"grid too large: must be <= {MAX_SCENARIOS} scenarios")

    duration, start, m = sim.duration_s, wind["start_s"], data.get("metrics", {})
    default = MetricSettings.default(duration)
    window = m.get("steady_window_s", default.steady_window_s)
    window = number(src, "metrics.steady_window_s", window, minimum=0, strict=True)
    if window > duration - start:
        src.fail("metrics.steady_window_s", window, f"must be <= duration_s - start_s = {duration - start:g}")
    variants = check_variants(src, p, axes, sim, window, samples)
    # checked in file order (messages cite the file's index), stored ascending: results, maps and
    # tables read in order whatever order the file gave
    axes = tuple(dataclasses.replace(a, values=tuple(sorted(a.values))) for a in axes)
    band = m.get("settle_band", default.settle_band)
    band = number(src, "metrics.settle_band", band, minimum=0, strict=True, maximum=1.0)

    risk = parse_risk(src, data.get("risk", {}), variants, h0)

    out_dir, hs = parse_output(src, data.get("output", {}), source, base_dir, axes)
    chunk, budget = parse_run(src, data.get("run", {}))
    sens = parse_sensitivity(src, data["sensitivity"], axes) if "sensitivity" in data else None
    stab = parse_stability(src, data["stability"], axes, p) if "stability" in data else None
    calib = parse_calibration(src, data["calibration"], p, sim, base_dir) if "calibration" in data else None
    if src.step_problem and calib is not None and (calib.series or any(t.dynamic for t in calib.targets)):
        raise ConfigError(src.step_problem)  # its peak targets and series are runs in time
    mech = parse_mechanism(src, data.get("mechanism", {}))
    site_cfg = parse_site(data, source, base_dir) if "climate" in data or "fatigue" in data else None
    dist = None
    if "distributed" in data:
        try:
            dist = Cluster(**data["distributed"])
        except ConfigError as e:
            raise ConfigError(f"{source}: {e}") from None
    spec = SweepSpec(
        system=system,
        params=p,
        sim=sim,
        axes=axes,
        metrics=MetricSettings(steady_window_s=window, settle_band=band),
        chunk_size=chunk,
        memory_budget_mb=budget,
        samples=samples,
        # with a site climate each chunk counts its own fatigue cycles where it runs (docs/model.md §22)
        fatigue=(
            site_study.fatigue_count(site_cfg, risk, site_study.transient_of(p.wind)) if site_cfg is not None else None
        ),
    )
    need_mb = bytes_per_scenario(spec) / 2**20  # refused before anything is allocated
    if need_mb > budget:
        src.fail(
            "run.memory_budget_mb",
            budget,
            f"one scenario needs ~{need_mb:.0f} MB (its frames every integration.output_dt_s and any turbulence "
            "field): raise the budget if the machine has it, or lengthen output_dt_s or shorten duration_s",
        )
    return SweepConfig(
        source=source,
        text=text,
        sweep=spec,
        risk=risk,
        out_dir=out_dir,
        history_scenarios=hs,
        sensitivity=sens,
        stability=stab,
        calibration=calib,
        distributed=dist,
        mechanism=mech,
        assumptions=assume,
        site=site_cfg,
        step_problem=src.step_problem,
    )


def default_sensitivity(cfg: SweepConfig) -> SensitivityConfig:
    """An empty [sensitivity] table's settings for a file that has none (its grid checked as for one)."""
    return parse_sensitivity(Src(cfg.source), {}, cfg.sweep.axes)


def default_stability(cfg: SweepConfig) -> StabilityConfig:
    """An empty [stability] table's settings for a file that has none (its grid checked as for one)."""
    return parse_stability(Src(cfg.source), {}, cfg.sweep.axes, cfg.sweep.params)


def load(path: str | Path, *, steady_only: bool = False) -> SweepConfig:
    """Read and validate a sweep TOML file (``steady_only``: see :func:`parse`)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{path}: file not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"{path}: cannot read: {e}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: TOML syntax error: {e}") from None
    return parse(data, str(path), text, base_dir=path.parent, steady_only=steady_only)
