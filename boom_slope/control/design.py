"""Controller design for a slow active suspension: the paper's root-locus lead design
(boom_slope.control.paper_lead) and an LQG design beside it (boom_slope.control.lqg), both under the
same actuator limits and requirements (boom_slope.control.requirements), analysed the same way
(boom_slope.control.analyzer), and measured (on the machine's simulator when there is one) to pick the
default; the frame-roll feedforward and the boom gyro's rate damping added where they help.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from boom_slope.control.analyzer import (
    Analyzer,
    DesignResult,
    envelope_amplitude,
    feedforward_effect,
    robustness,
)
from boom_slope.control.controller_design import ControllerDesign
from boom_slope.control.damping_design import running_plant
from boom_slope.control.evaluate import SlantedStep
from boom_slope.control.lqg import design_lqg
from boom_slope.control.paper_lead import design_paper_lead
from boom_slope.control.plant import Plant
from boom_slope.control.requirements import DesignError, DesignOptions, passive_settling_time

DESIGN_KINDS = ("paper_lead", "lqg")
DAMPING_GOAL = 0.4
TRAVEL_GOAL = 3.0  # a design step may take at most this x the actuator change it needs (no chatter)


@dataclass
class DesignSet:
    """The paper-style and the LQG design for one plant, each analysed and measured on the design step
    with the actuator's limits (by `evaluator`: the simulator of the machine when there is one), and
    which one is the default (the better one, measured: see `score` and `better`)."""

    plant: Plant
    options: DesignOptions
    horizon: float
    results: dict[str, DesignResult]
    failures: dict[str, str]
    measured: dict[str, Any]           # kind or "passive"/"passive_with_dampers" -> StepResponse
    default: str
    evaluator: str = ""
    step: SlantedStep | None = None    # the design step as measured
    step_bound: str = ""               # why it is smaller than asked ("" when it is not)
    choice: str = ""                   # why the default is the default
    feedforward_note: str = ""         # why there is no feedforward ("" when there is, or none was asked)
    damping_note: str = ""             # the rate damping chosen, or why none ("" when none was asked)

    def design(self, kind: str | None = None) -> ControllerDesign:
        kind = kind or self.default
        if kind not in self.results:
            raise DesignError(f"no {kind} design for '{self.plant.name}': {self.failures.get(kind, 'not made')}")
        return self.results[kind].design


@dataclass(frozen=True)
class Score:
    """A design's measured figures that choose the default: settled on the design step, without
    chatter (the commanded travel within TRAVEL_GOAL x the actuator change the step needs), meeting
    the damping goal, and how soon."""

    settled: bool
    travel_ratio: float
    dominant_damping: float
    settling_time: float

    def key(self) -> tuple:
        return (not self.settled, self.travel_ratio > TRAVEL_GOAL, self.dominant_damping < DAMPING_GOAL,
                self.settling_time)

    def describe(self) -> str:
        parts = ["settles" if self.settled else "does not settle"]
        if math.isfinite(self.travel_ratio):
            parts.append(f"travel {self.travel_ratio:.1f}x what the step needs")
        parts.append(f"dominant damping {self.dominant_damping:.2f}")
        if math.isfinite(self.settling_time):
            parts.append(f"settling {self.settling_time:.1f} s")
        return ", ".join(parts)


def score(result: DesignResult, response, tolerance: float) -> Score:
    m = response.metrics
    extra = getattr(response, "extra", {}) or {}
    travel = extra.get("travel")
    need = extra.get("travel_needed")
    ratio = travel / need if travel is not None and need else math.nan
    settled = math.isfinite(m.settling_time) and abs(m.final_error) <= tolerance
    return Score(settled, ratio, result.analysis.dominant_damping, m.settling_time)


def better(a, b) -> bool:
    """Score a is better than b (Score.key order). Kept for (dominant damping, settling time) pairs:
    meeting the damping goal first, then the shorter settling time."""
    if isinstance(a, tuple):
        ok_a, ok_b = a[0] >= DAMPING_GOAL, b[0] >= DAMPING_GOAL
        if ok_a != ok_b:
            return ok_a
        return a[1] < b[1]
    return a.key() < b.key()


def _step_response(evaluator, plant: Plant, design: ControllerDesign, step: SlantedStep, horizon: float):
    """A design measured on the design step with its rate damping (when it has one): on the linear
    plant, the plant with the damping closed inside; in the simulator, the damping run by the controller."""
    from boom_slope.control.evaluate import LinearPlantEvaluator

    filt = design.increment_filter()
    if design.damping is None:
        return evaluator.slanted_step(plant, filt, None, step, horizon)
    if isinstance(evaluator, LinearPlantEvaluator):
        inner = design.plant if design.plant.damping_loop is not None else running_plant(plant, design.damping)
        return evaluator.slanted_step(inner, filt, None, step, horizon)
    return evaluator.slanted_step(plant, filt, None, step, horizon, damping=design.damping)


def _measure(plant: Plant, results: dict[str, DesignResult], evaluator, step: SlantedStep, horizon: float,
             measure_passive: bool) -> dict[str, Any]:
    from boom_slope.control.evaluate import LinearPlantEvaluator

    measured: dict[str, Any] = {}
    linear = isinstance(evaluator, LinearPlantEvaluator)
    if measure_passive and (plant.theta_phi is not None or not linear):
        measured["passive"] = evaluator.slanted_step(plant, None, None, step, horizon)
        if plant.theta_phi_with_dampers is not None or not linear:
            measured["passive_with_dampers"] = evaluator.slanted_step(plant, None, None, step, horizon, dampers=True)
    for kind, result in results.items():
        measured[kind] = _step_response(evaluator, plant, result.design, step, horizon)
    return measured


def _designs(plant: Plant, options: DesignOptions, kinds: tuple[str, ...]):
    """(analyzer, results, failures) of every kind asked for, on `plant`."""
    analyzer = Analyzer(plant, options)
    results: dict[str, DesignResult] = {}
    failures: dict[str, str] = {}
    makers = {"paper_lead": lambda: design_paper_lead(plant, options, analyzer),
              "lqg": lambda: design_lqg(plant, options, analyzer)}
    for kind in kinds:
        try:
            results[kind] = makers[kind]()
        except DesignError as exc:
            failures[kind] = str(exc)
    return analyzer, results, failures


@dataclass(frozen=True)
class RoughField:
    """A rough field's frame roll and the ground under the boom, sampled at the loop rate (t, rad): on
    rough ground the frame's roll is not the boom's ground (the wheels' bumps, the tractor's roll on
    its tyres), and what of it the feedforward passes, the boom follows. boom_slope.tuning gives the
    machine's own (the open-loop frame and ground of its simulator's hill_drive)."""

    name: str
    t: np.ndarray
    frame_roll: np.ndarray
    ground: np.ndarray


FF_BAND_SCALES = (1.0, 0.7, 0.5, 0.35, 0.25)  # the feedforward's cut-off tried at these x its own on a rough field


def rough_field_rms(analyzer: Analyzer, design: ControllerDesign, ff, field: RoughField) -> float:
    """RMS roll to ground on `field` in the linear loop of `design` (on analyzer's plant) with the
    feedforward `ff` (None: feedback alone): the output disturbance θ/φ φ - ground, plus the feedforward's
    actuated target (clipped as the runtime clips it), through the closed loop."""
    from boom_slope.control.feedforward_design import slope_response
    from boom_slope.control.lti import LOOP_ROLL, closed_loop

    plant = analyzer.plant
    phi = field.frame_roll - field.frame_roll[0]
    ground = field.ground - field.frame_roll[0]
    r, _ = slope_response(plant, ff, field.t, phi)   # θ/φ φ + θ/u S u_ff - φ
    w = r + phi - ground
    y = closed_loop(design.controller(), analyzer.sampled).simulate(w)[:, LOOP_ROLL]
    keep = field.t >= min(20.0, 0.2 * field.t[-1])    # after the start's transient
    return float(np.sqrt(np.mean(np.square(y[keep]))))


def _rough_field_feedforward(plant: Plant, analyzer: Analyzer, design: ControllerDesign, ff, field: RoughField):
    """(feedforward or None, note): of the feedforward at its own cut-off and at FF_BAND_SCALES of it,
    the one with the least RMS roll to ground on the rough field; none when the feedback alone does
    better there."""
    from boom_slope.control.feedforward_design import FeedforwardError, design_feedforward

    alone = rough_field_rms(analyzer, design, None, field)
    best, best_rms = None, alone
    tried = []
    for scale in FF_BAND_SCALES:
        try:
            candidate = ff if scale == 1.0 else design_feedforward(plant, bandwidth=scale * ff.bandwidth)
        except (FeedforwardError, np.linalg.LinAlgError, ValueError):
            continue
        rms = rough_field_rms(analyzer, design, candidate, field)
        tried.append(f"{candidate.bandwidth / (2 * math.pi):.3f} Hz {math.degrees(rms):.3f}°")
        if rms < best_rms:
            best, best_rms = candidate, rms
    note = (f"on the rough field ({field.name}, linear model) RMS roll to ground {math.degrees(alone):.3f}° with "
            f"the feedback alone; with the feedforward cut off at " + ", ".join(tried))
    return best, note


def design_all(plant: Plant, options: DesignOptions | None = None, evaluator=None,
               kinds: tuple[str, ...] = DESIGN_KINDS, measure_passive: bool = True,
               rough_field: RoughField | None = None) -> DesignSet:
    """Both designs for a plant, each measured on the design step by `evaluator` (default
    LinearPlantEvaluator; `boom_slope.tuning.simulated.SimulatorEvaluator` for a simulated machine),
    and the better one, measured (`score`), as the default; the passive suspension (and with dampers)
    measured beside them unless `measure_passive` is false.

    With `options.rate_damping` (a boom gyro): each kind is first designed on the plant as it is (the
    feedback-only design), the resonance's rate damping is chosen with it (`choose_damping`), and the
    slope loop is designed again on the plant with that damping closed inside (`damped_plant`: every
    requirement, margin and the plant-set check on it; the damping loop's own margins checked over the
    plant set with the new loop, `check_damping`). The new loop is kept where it holds all that and
    measures no worse on the design step than the feedback-only design with the damping added; it
    carries the feedback-only design as its `fallback`, what the runtime runs without a boom rate.

    With a `rough_field` the feedforward's band is chosen on it too (`_rough_field_feedforward`): the
    cut-off of least RMS roll to ground there, or no feedforward where the feedback alone does better;
    the design step must still gain from it."""
    from boom_slope.control.evaluate import LinearPlantEvaluator

    options = options or DesignOptions()
    evaluator = evaluator or LinearPlantEvaluator()
    analyzer, results, failures = _designs(plant, options, kinds)
    if not results:
        raise DesignError("; ".join(failures.values()))
    step = analyzer.step
    damping_note = ""
    if options.rate_damping:
        results, damping_note = _damp(plant, options, results, evaluator, step, analyzer.horizon)
    ff_note = ""
    if options.feedforward:
        ff, ff_note = _feedforward(plant)
        if ff is not None:
            # the feedforward goes with a design only where, in the linear model, it makes that design's
            # design step better (peak and RMS roll to ground) than the feedback alone, on the plant as the
            # design runs on it: with its rate damping closed inside (running_plant), also for a feedback
            # designed without it. The feedforward is the physical plant's F = (1 - θ/φ) / θ/u; on the
            # damped plant (θ/φ' = θ/φ / Δ, θ/u' = θ/u / Δ) exact cancellation would take (Δ - θ/φ) / θ/u,
            # since the skyhook damping also resists the motion the feedforward asks for. That share is
            # left out on purpose (boom_slope.control.damping: measured); this check and the rough-field
            # choice measure the feedforward as it runs, the damping's resistance included.
            kept = {}
            for k, r in results.items():
                runs_on = running_plant(r.design.plant, r.design.damping)
                on = analyzer if runs_on is plant else Analyzer(runs_on, options)
                chosen = ff
                if rough_field is not None:
                    chosen, rough_note = _rough_field_feedforward(plant, on, r.design, ff, rough_field)
                    if chosen is None:
                        kept[k] = r
                        ff_note += f"{'; ' if ff_note else ''}no feedforward with the {k} design: {rough_note}"
                        continue
                    ff_note += (f"{'; ' if ff_note else ''}{k}: feedforward cut off at "
                                f"{chosen.bandwidth / (2 * math.pi):.3f} Hz: {rough_note}")
                with_ff = replace(r.design, feedforward=chosen)
                effect = feedforward_effect(on, with_ff)["design_step"]
                fb, both = effect["feedback"], effect["feedback_and_feedforward"]
                if both["peak_deg"] < fb["peak_deg"] and both["rms_deg"] < fb["rms_deg"]:
                    kept[k] = replace(r, design=with_ff)
                else:
                    kept[k] = r
                    ff_note += (f"{'; ' if ff_note else ''}no feedforward with the {k} design: on the design step it "
                                f"gives {both['peak_deg']:.2f}° peak, {both['rms_deg']:.2f}° RMS against the feedback's "
                                f"{fb['peak_deg']:.2f}°, {fb['rms_deg']:.2f}° alone (linear model)")
            results = kept
    name = getattr(evaluator, "name", type(evaluator).__name__)
    try:
        measured = _measure(plant, results, evaluator, step, analyzer.horizon, measure_passive)
        note = ""
    except (ArithmeticError, ValueError) as exc:
        if isinstance(evaluator, LinearPlantEvaluator):
            raise
        # the simulator failed on one of them: all measured again on the linear plant, and said so
        note = f" (the {name} failed: {type(exc).__name__}: {exc}; measured on the linear plant instead)"
        evaluator = LinearPlantEvaluator()
        name = evaluator.name
        measured = _measure(plant, results, evaluator, step, analyzer.horizon, measure_passive)
    # a design that does nothing useful is a refusal: settling the design step slower than the passive
    # suspension's own resonance decays
    passive_settling = passive_settling_time(plant, step)
    for kind in list(results):
        settling = measured[kind].metrics.settling_time
        if math.isfinite(passive_settling) and not settling <= passive_settling:
            failures[kind] = (f"{kind} design for '{plant.name}' does nothing useful: it settles the design step in "
                              f"{settling:.1f} s, slower than the passive suspension's resonance decays ({passive_settling:.1f} s)")
            del results[kind]
    if not results:
        raise DesignError("; ".join(failures.values()))
    scores = {kind: score(r, measured[kind], step.tolerance) for kind, r in results.items()}
    default = min(results, key=lambda kind: scores[kind].key())
    why_default = "; ".join(f"{kind}: {scores[kind].describe()}" for kind in results) + note
    return DesignSet(plant, options, analyzer.horizon, results, failures, measured, default, evaluator=name,
                     step=step, step_bound=analyzer.step_bound, choice=f"measured by the {name}: {why_default}",
                     feedforward_note=ff_note, damping_note=damping_note)


def _damp(plant: Plant, options: DesignOptions, results: dict[str, DesignResult], evaluator, step: SlantedStep,
          horizon: float) -> tuple[dict[str, DesignResult], str]:
    """Each design with the rate damping chosen for it, and its slope loop designed again on the damped
    plant where that holds and measures no worse (`design_all`); the note says what was done and why."""
    from boom_slope.control.damping_design import check_damping, choose_damping, damped_plant

    floor = (lambda q: options.damping_floor(q)) if options.min_damping_all is None else (
        lambda q: float(options.min_damping_all))
    notes = []
    out = dict(results)
    damped_designs: dict[Any, tuple] = {}   # one damped-plant design per damping (kinds chosen alike share it)
    for k, r in results.items():
        choice = choose_damping(r.design.controller(), plant, options.robust_gain_margin_db,
                                options.robust_phase_margin_deg, floor)
        if choice.damping is None:
            notes.append(f"{k}: {choice.note}")
            continue
        damping = choice.damping
        if not options.damped_redesign:
            worst = choice.worst
            out[k] = replace(r, design=replace(r.design, damping=damping))
            notes.append(f"{k}: {choice.note}; over the plant set the slope loop keeps GM {worst['gain_margin_db']:.1f} dB, "
                         f"PM {worst['phase_margin_deg']:.0f}°, damping {worst['min_damping']:.3f}, the damping loop "
                         f"GM {worst['inner_gain_margin_db']:.1f} dB")
            continue
        if damping not in damped_designs:
            # designed on a model of the damped plant without the washout (its slow pole, nearly cancelled
            # by its zero, would have the LQG's prescribed decay rate move it: a high gain, the sensor
            # noise's travel refused for every weight), then analysed on the damped plant as it is
            inner = damped_plant(plant, damping)
            model = replace(damped_plant(plant, damping, washout=False), name=plant.name)
            damped_designs[damping] = (inner, Analyzer(inner, options), *_designs(model, options, tuple(results))[1:])
        inner, inner_analyzer, redesigned, refused = damped_designs[damping]
        # the feedback-only loop as it runs with the damping: its figures (dominant damping, margins) on
        # the damped plant, so that the default is chosen on what runs
        feedback_only = replace(r, design=replace(r.design, damping=damping),
                                analysis=inner_analyzer.analyse(r.design))
        out[k] = feedback_only
        worst = choice.worst
        note = (f"{k}: {choice.note}; over the plant set the feedback-only slope loop keeps GM "
                f"{worst['gain_margin_db']:.1f} dB, PM {worst['phase_margin_deg']:.0f}°, damping "
                f"{worst['min_damping']:.3f}, the damping loop GM {worst['inner_gain_margin_db']:.1f} dB")
        # the slope loop designed again with the damping closed inside
        if k not in redesigned:
            notes.append(f"{note}; not designed again on the damped plant: {refused.get(k, 'no design')}")
            continue
        new = redesigned[k]
        new_design = replace(new.design, plant=inner, name=f"{new.design.name}_damped", damping=damping,
                             fallback=r.design)
        analysis = inner_analyzer.analyse(new_design)
        why = inner_analyzer.refusal(analysis, envelope_amplitude(k, options))
        if why is None:
            why, worst_new = check_damping(new_design.controller(), plant, damping, options.robust_gain_margin_db,
                                           options.robust_phase_margin_deg, floor)
        if why is not None:
            notes.append(f"{note}; the loop designed on the damped plant is not kept: {why}")
            continue
        candidate = replace(new, design=new_design, analysis=analysis,
                            robustness=robustness(inner_analyzer, new_design))
        old_score = score(feedback_only, _step_response(evaluator, plant, feedback_only.design, step, horizon),
                          step.tolerance)
        new_score = score(candidate, _step_response(evaluator, plant, candidate.design, step, horizon),
                          step.tolerance)
        if new_score.key() > old_score.key():
            notes.append(f"{note}; the loop designed on the damped plant is not kept: it measures worse on the "
                         f"design step ({new_score.describe()} against {old_score.describe()})")
            continue
        out[k] = candidate
        gm = analysis.margins.gain_margin_db if analysis.margins is not None else math.nan
        notes.append(f"{note}; slope loop designed again on the damped plant: nominal GM {gm:.1f} dB, over the "
                     f"plant set GM {worst_new['gain_margin_db']:.1f} dB, PM {worst_new['phase_margin_deg']:.0f}°, "
                     f"damping {worst_new['min_damping']:.3f}, the damping loop GM "
                     f"{worst_new['inner_gain_margin_db']:.1f} dB; measured {new_score.describe()} against the "
                     f"feedback-only design's {old_score.describe()}; the feedback-only design is its fallback "
                     "without a boom rate")
    return out, "; ".join(notes)


# ---------------------------------------------------------------------------------------------
# Frame-roll feedforward (boom_slope.control.feedforward_design), added to every design

def _feedforward(plant: Plant):
    from boom_slope.control.feedforward_design import FeedforwardError, design_feedforward

    if plant.theta_phi is None:
        return None, "the plant has no frame-roll model (theta_phi): feedback only"
    try:
        return design_feedforward(plant), ""
    except (FeedforwardError, np.linalg.LinAlgError) as exc:
        return None, f"no feedforward: {exc}"
