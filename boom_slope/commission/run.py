"""Commissioning a machine, step by step: checks and excitation (the `Sequencer` on a link), the bag,
identification with uncertainty, a robust design, the new design against the current one on the
preset's scenarios, the switch-over (only when confirmed), and an HTML report of every step.

Each step reuses the toolchain's own command (identify, design) or core (simulate's run_variant),
so commissioning gives what the nine commands of the README's tuning workflow give, in one run.
A failed step stops the run with its reason; nothing is loaded or written as a design then.
"""
from __future__ import annotations

import contextlib
import io
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from boom_slope.commission.core import Geometry, Limits, Plan, Sequencer


class CommissionError(RuntimeError):
    """A step could not run (not an abort: that is a result, with its reason)."""


@dataclass
class Played:
    """A multisine as the sequencer plays it: `settle` + `periods` whole periods from tau = 0."""

    ms: Any  # the identification's Multisine
    settle: int
    periods: int

    TAIL = 2.0  # s played past the last whole period, so that the record surely holds every period

    @property
    def duration(self) -> float:
        return (self.settle + self.periods) * self.ms.period_s + self.TAIL

    @property
    def offset(self) -> float:
        return float(self.ms.offset)

    def peak(self, derivative: int = 0) -> float:
        return float(self.ms.peak(derivative))

    def value(self, tau: float) -> float:
        return float(self.ms.position(float(tau)))

    def values(self, taus):
        return self.ms.position(taus)

    def rate(self, tau: float) -> float:
        return float(self.ms.velocity(float(tau)))


@dataclass
class Outcome:
    """What a commissioning run did, step by step (the report's content)."""

    preset: str
    out_dir: Path
    steps: list[dict] = field(default_factory=list)
    sequencer: dict | None = None
    identification: dict | None = None
    design: dict | None = None
    comparison: list[dict] = field(default_factory=list)
    loaded: bool = False
    parameter_file: Path | None = None
    stopped: str | None = None
    figures: dict[str, Path] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.stopped is None

    def as_dict(self) -> dict:
        return {"preset": self.preset, "ok": self.ok, "stopped": self.stopped, "steps": self.steps,
                "sequencer": self.sequencer, "identification": self.identification, "design": self.design,
                "comparison": self.comparison, "loaded": self.loaded,
                "parameter_file": None if self.parameter_file is None else str(self.parameter_file),
                "figures": {k: str(v) for k, v in self.figures.items()}}


def geometry_of(machine) -> Geometry:
    """What the preset says the checks should see (its nominal machine)."""
    p = machine.plant
    sensor = machine.sensor
    return Geometry(rest_position=float(p.rest_u), stroke=(float(p.actuator_range[0]), float(p.actuator_range[1])),
                    max_speed=float(machine.actuator.max_speed), sensor_height=float(p.sensor_rest_height),
                    min_range=float(sensor.get("min_range", 0.0)), max_range=float(sensor.get("max_range", 10.0)),
                    dc_gain=float(machine.linear.dc_gain),
                    resonance_hz=float(machine.linear.natural_frequency) / (2 * math.pi))


def design_excitation(machine, period: float, settle: int, periods: int, max_roll: float, seed: int = 0):
    """The multisine for this machine (boom_slope.sim.excitation's design: a quarter of the stroke,
    half the motor's speed, the predicted roll within `max_roll`, lines held down near the preset's
    resonance), 0.02..2 Hz or what the period allows."""
    from boom_slope.sim.excitation import Excitation

    fmin = max(0.02, 2.0 / period)
    exc = Excitation.from_mapping({"period": period, "settle_periods": settle, "periods": periods,
                                   "frequency_min": fmin, "frequency_max": 2.0, "lines": 80,
                                   "amplitude_fraction": 0.25, "shape": "prior", "max_roll": max_roll,
                                   "seed": seed}, "excitation")
    return exc, exc.multisine(machine)


def _cli_json(argv: list[str]) -> dict:
    """A boom-slope subcommand (identify, design) run with --json, its output parsed; its one-line
    error as CommissionError. The command modules themselves, so the run is what the user would type."""
    import argparse

    from boom_slope.commands import CommandError, design, identify
    from boom_slope.config import ConfigError
    from boom_slope.params import ParameterError

    module = {"identify": identify, "design": design}[argv[0]]
    parser = argparse.ArgumentParser(prog=f"boom-slope {argv[0]}")
    module.add_arguments(parser)
    args = parser.parse_args([*argv[1:], "--json"])
    out, err = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = module.run(args)
    except (CommandError, ConfigError, ParameterError) as exc:
        raise CommissionError(f"boom-slope {argv[0]}: {exc}") from exc
    if code:
        raise CommissionError(f"boom-slope {argv[0]} exited {code}: {err.getvalue().strip()[-300:]}")
    return json.loads(out.getvalue())


def commission(preset: str, link, out_dir: Path, *, yes: bool = False, limits: Limits | None = None,
               plan: Plan | None = None, period: float = 100.0, settle: int = 1, periods: int = 4,
               scenarios: tuple[str, ...] = ("hill_drive", "turn_on_slope"), scenario_duration: float | None = 60.0,
               current: Path | None = None, load=None, confirm=None, say=print) -> Outcome:
    """The whole run on `link` (e.g. commission.simlink.SimulatorLink). `load(values)` puts a design
    live (returns None or the reason it was refused); without `yes` (or `confirm(question)` answering
    True) nothing is loaded or written."""
    from boom_slope.config import preset_path
    from boom_slope.sim.compose import load_machine

    limits = limits or Limits()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    preset_file = preset_path(preset)
    machine = load_machine(preset_file)
    outcome = Outcome(str(preset), out_dir)

    wall0 = time.monotonic()

    def step(name: str, ok: bool, detail: str, **values):
        outcome.steps.append({"step": name, "ok": ok, "detail": detail, **values})
        say(f"[{len(outcome.steps)} {time.monotonic() - wall0:5.0f} s] {name}: {'ok' if ok else 'STOP'}: {detail}")
        if not ok and outcome.stopped is None:
            outcome.stopped = f"{name}: {detail}"
        return ok

    # -- 1-2. checks and excitation, on the machine -----------------------------------------------
    geometry = geometry_of(machine)
    _exc, ms = design_excitation(machine, period, settle, periods, max_roll=0.5 * limits.max_roll)
    played = Played(ms, settle, periods)
    span = geometry.stroke[1] - geometry.stroke[0]
    plan = plan or Plan(move_amplitude=0.05 * span, lead_in_speed=0.05 * geometry.max_speed,
                        safe_speed=0.05 * geometry.max_speed, feedback_delay=float(getattr(link, "lead", 0.0)))
    seq = Sequencer(geometry, played, limits, plan)
    say(f"[commission] {preset}: checks, then a {ms.harmonics.size}-line multisine {ms.frequencies_hz[0]:.3g}.."
        f"{ms.frequencies_hz[-1]:.3g} Hz, {settle}+{periods} periods of {period:g} s, controller OFF, on the {link.kind}")
    bag = out_dir / "bag"
    if bag.exists():
        raise CommissionError(f"bag directory '{bag}' exists already: commission into a new directory")
    if hasattr(link, "driver_limits"):  # a running driver reports its own end stops: checked before anything moves
        from boom_slope.commission.core import check_driver_limits

        check = check_driver_limits(geometry, link.driver_limits(), plan.move_amplitude,
                                    (ms.offset - ms.peak(0), ms.offset + ms.peak(0)))
        if not step(f"check {check.name}", check.ok, check.detail):
            write_report(outcome)
            return outcome
    try:
        link.run(seq, bag)
    finally:
        outcome.sequencer = seq.summary()
        if getattr(link, "restored", None):
            outcome.sequencer["controller_restored"] = link.restored
    for c in seq.checks:
        step(f"check {c.name}", c.ok, c.detail)
    if seq.abort_reason is not None:
        where = "during the excitation" if seq.excitation_start is not None else "before the excitation"
        step("excitation", False, f"aborted {where}: {seq.abort_reason}; the actuator returned to rest "
             f"{geometry.rest_position:.4g} and was held, nothing loaded")
    else:
        from boom_slope.commission.core import repeatability

        s = link.result.series
        repeat = repeatability(s["t"], s["actuator_position"], seq.excitation_start, ms.period_s, settle, periods)
        said = "" if not math.isfinite(repeat) else (
            f"; the actuator repeated its path period to period within {100 * repeat:.2g} % RMS"
            + (" (much more than a potentiometer's noise: commands relayed late or dropped, a loaded machine? "
               "identification takes the measured motion, but its uncertainty grows)" if repeat > 0.2 else ""))  # a fifth of the motion
        step("excitation", True, f"played {played.duration:g} s; roll stayed within ±{math.degrees(limits.max_roll):g}°, "
             f"tips above {limits.min_tip_height:g} m{said}", actuator_repeatability=repeat)
    outcome.figures["run"] = _run_figure(link.result, seq, out_dir / "run.png", limits)
    if not outcome.ok:
        write_report(outcome)
        return outcome

    # -- 3. identification ---------------------------------------------------------------------
    # the sensors' ping -> stamp delay: the link's own (the simulator's sensor), else the preset's
    # sensor as the simulator models it (what a user takes from the datasheet)
    if hasattr(link, "sensor_stamp_delay"):
        output_delay = link.sensor_stamp_delay()
    else:
        from boom_slope.commission.simlink import preset_sensor_stamp_delay

        output_delay = preset_sensor_stamp_delay(machine)
    ms_file = out_dir / "excitation.yaml"
    ms.write(str(ms_file))
    model = out_dir / "model.yaml"
    start, end = seq.excitation_start, seq.excitation_start + played.duration - 0.5 * Played.TAIL
    try:
        ident = _cli_json(["identify", str(bag), "--excitation", str(ms_file), "--preset", str(preset_file),
                           "--output-delay", f"{output_delay:.6g}", "--start", f"{start:.6f}",
                           "--end", f"{end:.6f}", "--skip-periods", str(settle), "-o", str(model)])
    except CommissionError as exc_:
        step("identification", False, str(exc_))
        write_report(outcome)
        return outcome
    outcome.identification = ident
    outcome.figures["frf"] = Path(ident["plot"]) if ident.get("plot") else None
    fn, zeta = ident.get("natural_frequency_hz"), ident.get("damping_ratio")
    if fn is None:
        step("identification", False, "no resonance the data support: " + "; ".join(ident.get("warnings", [])))
        write_report(outcome)
        return outcome
    step("identification", True, f"resonance {fn:.4g} ± {ident['natural_frequency_std_hz']:.2g} Hz (preset "
         f"{geometry.resonance_hz:.4g} Hz), ζ = {zeta:.3g} ± {ident['damping_ratio_std']:.2g} (preset "
         f"{machine.linear.damping_ratio:.3g}), delay {1e3 * (ident.get('delay_s') or 0):.3g} ms, orders "
         f"{ident['orders']}", resonance_hz=fn, damping_ratio=zeta)

    # -- 3b. robust design from the model (its identified delay added to the loop's) -------------
    from boom_slope.control.plant import PlantError
    from boom_slope.tuning.plant import plant_from_model_file

    try:
        plant = plant_from_model_file(model)
    except PlantError as exc_:  # the model and the preset disagree: said in the report, not a traceback
        step("design", False, str(exc_))
        write_report(outcome)
        return outcome
    delay = float(plant.delay) + max(0.0, float(ident.get("delay_s") or 0.0))
    controller = out_dir / "controller_candidate.yaml"
    try:
        rep = _cli_json(["design", str(model), "--delay", f"{delay:.6g}", "-o", str(controller),
                         "--plots", str(out_dir / "design")])
    except CommissionError as exc_:
        step("design", False, str(exc_))
        write_report(outcome)
        return outcome
    chosen = rep["chosen"]
    entry = rep["designs"][chosen]
    rob = entry.get("robustness") or {}
    outcome.design = {"chosen": chosen, "delay_s": delay, "model_delay_s": ident.get("delay_s"),
                      "loop_delay_s": float(plant.delay), "robustness": rob, "entry": _small(entry),
                      "plots": rep.get("plots", []), "file": str(controller)}
    refusal = rob.get("refusal")
    gated = gated_worst(rob)
    outcome.design["gated_worst"] = gated
    floors = robustness_floors()
    if refusal or not gated or not gated["stable"] or gated["gain_margin_db"] < floors[0] or gated["phase_margin_deg"] < floors[1]:
        step("design", False, f"the {chosen} design does not hold the robustness floors ({floors[0]:g} dB, "
             f"{floors[1]:g}°): {refusal or gated}")
        write_report(outcome)
        return outcome
    step("design", True, f"{chosen}, for a loop delay of {1e3 * delay:.0f} ms ({1e3 * plant.delay:.0f} ms loop + "
         f"{1e3 * max(0.0, ident.get('delay_s') or 0):.1f} ms identified); over the gated plant set (resonance "
         f"±15 %, damping x0.5/x2, delay +50 %) worst gain margin {gated['gain_margin_db']:.1f} dB, phase margin "
         f"{gated['phase_margin_deg']:.1f}° (floors {floors[0]:g} dB, {floors[1]:g}°), all stable", gated_worst=gated)

    # -- 3c. the new design against the current one on the preset's scenarios ----------------------
    current_file = current or _current_design(preset_file, out_dir / "controller_current.yaml")
    # the simulator of the machine as identified: the preset's inertia and damping moved until its
    # linear model has the identified resonance and damping ratio
    from boom_slope.commission.simlink import scaled_machine

    calibrated, cal_fn, cal_zeta, changed = scaled_machine(
        preset_file, fn / geometry.resonance_hz, zeta / float(machine.linear.damping_ratio))
    outcome.design["calibrated_machine"] = {"resonance_hz": cal_fn, "damping_ratio": cal_zeta, **changed}
    outcome.comparison = compare(calibrated, scenarios, {"current": current_file, "new": controller},
                                 scenario_duration)
    outcome.figures["comparison"] = _comparison_figure(outcome.comparison, out_dir / "comparison.png")
    lines, better = [], []
    for row in outcome.comparison:
        better.append(row["new"]["rms_deg"] < row["current"]["rms_deg"])
        lines.append(f"{row['scenario']}: RMS roll to ground {row['current']['rms_deg']:.2f}° -> {row['new']['rms_deg']:.2f}° "
                     f"({'better' if better[-1] else 'worse'}), peak {row['current']['peak_deg']:.2f}° -> "
                     f"{row['new']['peak_deg']:.2f}°")
    where = f" (the preset's machine with the identified resonance {cal_fn:.4g} Hz and damping {cal_zeta:.3g})"
    if better and not any(better):
        step("comparison", False, "the current design does better on every scenario: " + "; ".join(lines) + where)
        write_report(outcome)
        return outcome
    step("comparison", True, "; ".join(lines) + where)

    # -- 4. switch-over ------------------------------------------------------------------------
    from boom_slope.control.params import complete_values, read_param_file, validate_values

    values = complete_values(read_param_file(controller))
    reason = validate_values(values)
    if reason is not None:
        step("switch-over", False, f"the slope_controller would refuse the design: {reason}")
    elif not (yes or (confirm is not None and confirm(f"switch over to {chosen} ({controller.name})?"))):
        step("switch-over", True, f"not confirmed (--yes or the prompt): nothing loaded, nothing written; the candidate is "
             f"{controller}")
    else:
        # live: the file's own parameters (the node has the rest already), set as one atomic change
        refused = load(read_param_file(controller)) if load is not None else None
        if refused:
            step("switch-over", False, f"the running slope_controller refused it: {refused}")
        else:
            final = out_dir / "controller.yaml"
            final.write_text(controller.read_text())
            outcome.parameter_file, outcome.loaded = final, load is not None
            # what the link read back from the running controller after the atomic set (GraphLink.load
            # refuses a value that reads back different): the report names it
            read_back = list(getattr(link, "loaded_names", None) or [])
            live = ""
            if load is not None:
                live = "loaded live through the parameters" + (
                    f" ({len(read_back)} set as one atomic change and read back equal from the running "
                    f"slope_controller, design.name '{values.get('design.name')}')" if read_back else "") + " and "
            step("switch-over", True, live + f"written as {final}", read_back=read_back)
    write_report(outcome)
    return outcome


def robustness_floors() -> tuple[float, float]:
    """The gain and phase margins every gated variant must keep (the design's robust floors)."""
    from boom_slope.control.requirements import DesignOptions

    o = DesignOptions()
    return float(o.robust_gain_margin_db), float(o.robust_phase_margin_deg)


def gated_worst(rob: dict) -> dict:
    """The worst gain and phase margin and damping over the plant set's gated variants, all stable."""
    from boom_slope.control.robustness import PLANT_SET

    gated = [rob.get("variants", {}).get(v.name) for v in PLANT_SET if v.gate]
    if not gated or any(g is None for g in gated):
        return {}
    return {"gain_margin_db": min(float(g["gain_margin_db"]) for g in gated),
            "phase_margin_deg": min(float(g["phase_margin_deg"]) for g in gated),
            "min_damping": min(float(g["min_damping"]) for g in gated),
            "stable": all(bool(g["stable"]) for g in gated)}


def _small(entry: dict) -> dict:
    keep = ("name", "kind", "margins", "supported_sensitivity", "dominant_damping")
    return {k: entry[k] for k in keep if k in entry}


def _current_design(preset_file: Path, path: Path) -> Path:
    """The design the machine runs today: the preset's default (what boom-slope sim loads)."""
    from boom_slope.control.params import design_parameters, write_param_file
    from boom_slope.sim.compose import load_machine
    from boom_slope.tuning.plant import design_plant
    from boom_slope.tuning.simulated import design_machine

    machine = load_machine(preset_file)
    design = design_machine(machine, design_plant(machine)).design()
    write_param_file(path, design_parameters(design), header=f"the current design: {design.kind} '{design.name}' "
                     f"for {machine.name} (the preset's default)")
    return path


def compare(machine, scenarios, files: dict[str, Path], duration: float | None) -> list[dict]:
    """Each design on each scenario in the in-process simulator: roll to ground RMS and peak, tips."""
    import numpy as np

    from boom_slope.sim.scenario import load_scenario
    from boom_slope.tuning.controllers import run_variant

    rows = []
    for name in scenarios:
        sc = load_scenario(name)
        if duration is not None and duration < sc.duration:
            sc = sc.with_(duration=duration)
        row = {"scenario": name, "duration_s": sc.duration}
        for label, path in files.items():
            r = run_variant(sc, machine, "controller", controller_file=path)
            s = r.series
            keep = s["t"] >= min(5.0, 0.5 * s["t"][-1])
            e = s["roll_to_ground"][keep]
            row[label] = {"rms_deg": math.degrees(float(np.sqrt(np.mean(e ** 2)))),
                          "peak_deg": math.degrees(float(np.max(np.abs(e)))),
                          "min_tip_m": float(min(np.min(s["tip_height_left"]), np.min(s["tip_height_right"])))}
            row[f"{label}_series"] = {"t": s["t"], "roll_to_ground": s["roll_to_ground"]}
        rows.append(row)
    return rows


# -- figures and the report ------------------------------------------------------------------------
def _run_figure(result, seq, path: Path, limits: Limits) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    s = result.series
    fig, ax = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    ax[0].plot(s["t"], s["actuator_position"], label="actuator")
    ax[0].plot(s["t"], s["command_position"], lw=0.7, label="command")
    ax[0].set_ylabel(f"actuator [{result.machine['actuator_unit']}]")
    rest = seq.rest_roll if math.isfinite(seq.rest_roll) else 0.0
    if "roll_to_ground" in s:  # the simulator's truth (a machine has only its estimate)
        ax[1].plot(s["t"], np.degrees(s["roll_to_ground"]), label="roll to ground (truth)")
    ax[1].plot(s["t"], np.degrees(s["estimate_roll"]), lw=0.7, label="estimate")
    for sign in (-1, 1):
        ax[1].axhline(math.degrees(rest + sign * limits.max_roll), color="r", ls="--", lw=0.8)
    ax[1].set_ylabel("roll [deg]")
    ax[2].plot(s["t"], s["tip_height_left"], label="left tip")
    ax[2].plot(s["t"], s["tip_height_right"], label="right tip")
    ax[2].axhline(limits.min_tip_height, color="r", ls="--", lw=0.8, label="limit")
    ax[2].set_ylabel("tip height [m]")
    ax[2].set_xlabel("t [s]")
    for t, event in seq.events:
        for a in ax:
            a.axvline(t, color="k", lw=0.4, alpha=0.5)
        ax[0].text(t, ax[0].get_ylim()[1], event.split(":")[0], fontsize=7, rotation=90, va="top")
    for a in ax:
        a.legend(fontsize=7, loc="lower right")
    fig.suptitle("commissioning run: checks, excitation (controller OFF)" +
                 (f"\nABORTED: {seq.abort_reason[:90]}" if seq.abort_reason else ""), fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def _comparison_figure(rows: list[dict], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, axes = plt.subplots(len(rows), 1, figsize=(9, 2.8 * len(rows)), squeeze=False)
    for ax, row in zip(axes[:, 0], rows):
        for label in ("current", "new"):
            s = row[f"{label}_series"]
            ax.plot(s["t"], np.degrees(s["roll_to_ground"]), lw=0.8,
                    label=f"{label}: RMS {row[label]['rms_deg']:.2f}°")
        ax.set_title(row["scenario"], fontsize=9)
        ax.set_ylabel("roll to ground [deg]")
        ax.legend(fontsize=7)
    axes[-1, 0].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def write_report(outcome: Outcome) -> Path:
    """index.html beside the run: every step with its verdict, the limits, the figures."""
    import html
    import os

    def rel(p) -> str:
        return html.escape(os.path.relpath(p, outcome.out_dir))

    parts = [f"<html><head><meta charset='utf-8'><title>commissioning {html.escape(outcome.preset)}</title>"
             "<style>body{font-family:sans-serif;max-width:1000px;margin:auto}td,th{padding:3px 8px;"
             "border-bottom:1px solid #ddd}.ok{color:#070}.stop{color:#b00;font-weight:bold}</style></head><body>",
             f"<h1>Commissioning {html.escape(outcome.preset)}</h1>"]
    if outcome.stopped:
        parts.append(f"<p class='stop'>Stopped: {html.escape(outcome.stopped)}. Nothing was loaded.</p>")
    else:
        if outcome.loaded:
            done = ("; the design is loaded live on the running slope_controller (its parameters read back) and "
                    f"written as {html.escape(str(outcome.parameter_file))}")
        elif outcome.parameter_file:
            done = f"; the design is written as {html.escape(str(outcome.parameter_file))}"
        else:
            done = "; nothing loaded (not confirmed)"
        parts.append(f"<p class='ok'>Every step passed{done}.</p>")
    parts.append("<h2>Steps</h2><table><tr><th>#</th><th>step</th><th>result</th><th>detail</th></tr>")
    for i, s in enumerate(outcome.steps, 1):
        parts.append(f"<tr><td>{i}</td><td>{html.escape(s['step'])}</td><td class='{'ok' if s['ok'] else 'stop'}'>"
                     f"{'ok' if s['ok'] else 'STOP'}</td><td>{html.escape(s['detail'])}</td></tr>")
    parts.append("</table>")
    if outcome.sequencer:
        lim = outcome.sequencer["limits"]
        parts.append("<h2>Limits</h2><p>" + ", ".join(f"{html.escape(k)} = {v:g}" for k, v in lim.items()) +
                     "</p><h2>Run</h2><ul>" + "".join(f"<li>t = {e['t']:.2f} s: {html.escape(e['event'])}</li>"
                                                      for e in outcome.sequencer["events"]) + "</ul>")
    for key, title in (("run", "Checks and excitation"), ("frf", "FRF and fit (identification)"),
                       ("comparison", "Current and new design on the preset's scenarios")):
        p = outcome.figures.get(key)
        if p is not None and Path(p).exists():
            parts.append(f"<h2>{title}</h2><img src='{rel(p)}' style='max-width:100%'>")
    said = (outcome.identification or {}).get("warnings") or []
    if said:
        parts.append("<h2>Identification's warnings</h2><ul>" + "".join(f"<li>{html.escape(w)}</li>" for w in said)
                     + "</ul>")
    if outcome.design:
        parts.append("<h2>Design</h2><pre>" + html.escape(json.dumps(
            {k: v for k, v in outcome.design.items() if k != "plots"}, indent=1, default=str)[:6000]) + "</pre>")
        for p in outcome.design.get("plots", []):
            if Path(p).exists():
                parts.append(f"<img src='{rel(p)}' style='max-width:48%'>")
    parts.append("</body></html>")
    path = outcome.out_dir / "index.html"
    path.write_text("\n".join(parts))
    summary = outcome.as_dict()
    summary["comparison"] = [{k: v for k, v in row.items() if not k.endswith("_series")} for row in outcome.comparison]
    (outcome.out_dir / "commission.json").write_text(json.dumps(summary, indent=1, default=str))
    return path
