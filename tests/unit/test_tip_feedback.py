"""Closing the loop on the measured tip: the pure parts (jam_controller.tip_feedback) and the execution
policy with tip_feedback measured, in a simulated loop of the test's own: ideal regulators, a plant
that is the arm's model with other constants, a motion capture with noise and latency."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from jam_controller.execution import ExecutionConfig, ExecutionTracker, Outcome, Phase
from jam_controller.faults import Level
from jam_controller.tip_feedback import (TipFeedback, TipFilter, TipObservation, TipStatus, fit_mismatch, jacobian,
                                         tip_step)
from jam_model.kinematics import forward_kinematics
from jam_model.scene import load_scene

SCENES = Path(__file__).resolve().parents[2] / "config" / "scenes"
ARM = load_scene(SCENES / "arm.yaml")
PATTERN = [np.array([True, False, False, False]), np.array([False, True, False, False])]


# ----------------------------------------------------------------------------- TipFilter
def test_the_filter_smooths_the_noise_by_the_factor_of_an_exponential_filter():
    rng = np.random.default_rng(5)
    f = TipFilter(filter_time=0.1, timeout=0.2, min_samples=5)
    truth = np.array([0.1, 0.05, 0.2])
    values = []
    for k in range(3000):
        f.add(k * 0.01, truth + rng.normal(0.0, 1e-3, 3))
        values.append(f.value)
    alpha = 1.0 - math.exp(-0.01 / 0.1)
    expected = 1e-3 * math.sqrt(alpha / (2.0 - alpha))
    assert f.std == pytest.approx(expected, rel=0.15)
    assert np.std(np.array(values[500:]), axis=0) == pytest.approx([expected] * 3, rel=0.15)


def test_a_moving_tip_before_the_settled_instant_is_not_taken_for_noise():
    f = TipFilter(filter_time=0.1, timeout=0.2, min_samples=5)
    f.reset(since=1.0)
    for k in range(100):                     # 1 m/s of motion before the settled instant
        f.add(0.01 * k, (0.01 * k, 0.0, 0.1))
    for k in range(50):                      # then still, noiseless
        f.add(1.0 + 0.01 * k, (0.0, 0.0, 0.1))
    assert f.std == 0.0


def test_only_samples_stamped_after_the_change_count_and_stale_means_stopped():
    f = TipFilter(filter_time=0.1, timeout=0.2, min_samples=5)
    assert f.status(0.0) is TipStatus.NONE
    for k in range(10):
        f.add(1.0 + 0.01 * k, (0.0, 0.0, 0.1))
    assert f.status(1.1) is TipStatus.FRESH
    f.reset(since=1.5)                          # a command at 1.2 s, settle_time 0.3 s
    for k in range(10):
        f.add(1.1 + 0.04 * k, (0.0, 0.0, 0.2))  # stamps 1.1 .. 1.46: before the settled instant
    assert f.status(1.47) is TipStatus.NONE and f.samples == 0
    for k in range(5):
        f.add(1.5 + 0.01 * k, (0.0, 0.0, 0.3))
    assert f.status(1.55) is TipStatus.FRESH
    assert f.value == pytest.approx([0.0, 0.0, 0.3])
    f.add(1.2, (9.0, 9.0, 9.0))                 # older than the newest: out of order, ignored
    f.add(1.6, (math.nan, 0.0, 0.3))            # not finite: ignored
    assert f.value == pytest.approx([0.0, 0.0, 0.3])
    assert f.status(1.54 + 0.2) is TipStatus.FRESH
    assert f.status(1.54 + 0.2001) is TipStatus.STALE
    assert f.age(2.04) == pytest.approx(0.5)


# ----------------------------------------------------------------------------- Jacobian step
def linear_predict(A, b):
    def predict(p):
        x = A @ np.array([p["a"], p["b"]]) + b
        T = np.eye(4)
        T[:3, 3] = x
        return T[None]
    return predict


def test_the_jacobian_of_a_linear_model_is_its_matrix_and_the_step_removes_the_error():
    A = np.array([[2e-6, 0.0], [0.0, -1e-6], [1e-6, 1e-6]])
    predict = linear_predict(A, np.array([0.0, 0.0, 0.1]))
    J = jacobian(predict, {"a": 5e3, "b": 5e3}, ["a", "b"])
    assert np.allclose(J, A, rtol=1e-9, atol=1e-15)
    error = (A @ np.array([1e3, -500.0]))[None]           # reachable by +1 kPa, -0.5 kPa
    step = tip_step(J, error, {"a": 5e3, "b": 5e3}, ["a", "b"], 15e3, 3e3)
    assert step.setpoints == pytest.approx({"a": 6e3, "b": 4.5e3}, abs=1e-6)
    assert step.expected_error < 1e-12 and not step.limited


def test_a_step_is_bounded_per_trim_and_by_the_pressure_range():
    A = np.array([[1e-6, 0.0], [0.0, 1e-6], [0.0, 0.0]])
    J = A
    big = (A @ np.array([8e3, 4e3]))[None]
    step = tip_step(J, big, {"a": 5e3, "b": 5e3}, ["a", "b"], 15e3, 3e3)
    assert step.setpoints == pytest.approx({"a": 8e3, "b": 6.5e3}) and step.limited     # scaled to 3 kPa at most
    step = tip_step(J, big, {"a": 14e3, "b": 5e3}, ["a", "b"], 15e3, 3e3)
    assert step.setpoints["a"] == 15e3 and step.limited
    assert tip_step(J, big, {"a": 15e3, "b": 15e3}, ["a", "b"], 15e3, 3e3) is None   # nothing left to change


def test_the_fit_finds_the_plants_ogden_unit_and_fiber_radius_from_the_tips_of_one_pattern():
    """The plant has the Ogden unit x 1.15 and 13.5 mm fibers (the arm's are 12.5 mm): from three tips of
    one pattern at nearby pressures (as a settling run gives them) both come back."""
    samples = [np.array(p) for p in ([6.5e3, 5e3], [7.5e3, 5.6e3], [7.9e3, 5.9e3])]

    def tips(unit, radius, p):
        segments = [dataclasses.replace(s, fiber_radius=radius) for s in ARM.segments]
        return forward_kinematics(segments, PATTERN, p, dataclasses.replace(ARM.ogden, unit=unit)).tip[:3, 3]

    measured = [tips(1.15 * ARM.ogden.unit, 13.5e-3, p) for p in samples]
    fit = fit_mismatch(lambda u, k: np.concatenate([tips(u, k * 12.5e-3, p) - m for p, m in zip(samples, measured)]),
                       ARM.ogden.unit, (ARM.ogden.unit, 1.0), len(samples))
    assert fit.unit == pytest.approx(1.15 * ARM.ogden.unit, rel=1e-3)
    assert fit.radius_scale == pytest.approx(13.5 / 12.5, rel=1e-3)
    assert fit.rms_after < 1e-5 < 1e-2 < fit.rms_before
    assert "+15.0 %" in fit.text() and "x 1.0800" in fit.text()


def test_a_fit_that_cannot_improve_keeps_the_model():
    fit = fit_mismatch(lambda u, k: np.zeros(6), ARM.ogden.unit, (1.1 * ARM.ogden.unit, 0.9), 2)
    assert (fit.unit, fit.radius_scale) == (pytest.approx(1.1 * ARM.ogden.unit), pytest.approx(0.9))
    assert fit.rms_before == fit.rms_after == 0.0


# ----------------------------------------------------------------------------- the loop on the tip
def arm_tip(ogden, segments, pressures):
    return forward_kinematics(segments, PATTERN, np.array(pressures), ogden).tip


PLANT_OGDEN = dataclasses.replace(ARM.ogden, unit=1.2 * ARM.ogden.unit)       # a model 20 % off


class Loop:
    """The tracker, ideal regulators, a plant and a motion capture (noise std m, latency s), on a 10 ms clock."""

    def __init__(self, feedback, target_pressures, noise=0.0, latency=0.0, plant_ogden=PLANT_OGDEN,
                 plant_segments=ARM.segments, seed=1, replans_left=0):
        self.plant_ogden, self.plant_segments = plant_ogden, plant_segments
        self.rng = np.random.default_rng(seed)
        self.noise, self.latency = noise, latency
        self.t = 100.0
        self.config = ExecutionConfig(pressure_max=15e3, tip_feedback=feedback)
        self.tracker = ExecutionTracker(self.config)
        # The plan: the model's pressures for a target the plant reaches at target_pressures (same pattern):
        # the plant's wall is 1.2 x stiffer, the model reaches the plant's tip at P / 1.2 (eq 28).
        self.target = arm_tip(plant_ogden, plant_segments, target_pressures)
        plan = {"seg0": target_pressures[0] / 1.2, "seg1": target_pressures[1] / 1.2}
        self.filter = TipFilter(filter_time=0.1, timeout=0.2)
        self.pressures = dict(plan)
        self.tracker.start(1, plan, [self.target], self.t, replans_left=replans_left)
        self.filter.reset(self.t + self.config.settle_time)
        self.sequence = 1
        self.in_flight = []          # (release time, stamp, position)
        self.tips_on = True
        self.updates = []

    def predict(self, pressures):
        return arm_tip(ARM.ogden, ARM.segments, [pressures["seg0"], pressures["seg1"]])[None]

    def measured_tip(self):
        return arm_tip(self.plant_ogden, self.plant_segments, [self.pressures["seg0"], self.pressures["seg1"]])[:3, 3]

    def step(self):
        self.t += 0.01
        if self.tips_on:
            noise = self.rng.normal(0, self.noise, 3) if self.noise else 0.0
            self.in_flight.append((self.t + self.latency, self.t, self.measured_tip() + noise))
        for item in [i for i in self.in_flight if i[0] <= self.t + 1e-12]:
            self.filter.add(item[1], item[2])
            self.in_flight.remove(item)
        status = self.filter.status(self.t)
        tip = TipObservation(self.filter.value[None], self.filter.std, self.filter.samples) \
            if status is TipStatus.FRESH else None
        update = self.tracker.update(now=self.t, last_sequence=self.sequence, vented=False, faults=[],
                                     measured=dict(self.pressures), predict=self.predict, tip=tip, tip_status=status)
        self.updates.append(update)
        if update.new_setpoints is not None:
            self.sequence += 1
            self.tracker.retarget(self.sequence, self.t)
            self.pressures = dict(update.new_setpoints)        # ideal regulators
            self.filter.reset(self.t + self.config.settle_time)
        return update

    def run(self, seconds, until_replan=False):
        out = []
        for _ in range(int(round(seconds / 0.01))):
            out.append(self.step())
            if until_replan and out[-1].replan:
                break
        return out

    def reports(self):
        return [u.report for u in self.updates if u.report]

    def true_error(self):
        return float(np.linalg.norm(self.measured_tip() - self.target[:3, 3]))


def test_with_the_model_judging_the_plan_is_reached_while_the_tip_is_far_off_and_the_text_says_so():
    loop = Loop(TipFeedback.MODEL, (8e3, 6e3))
    loop.run(1.0)
    assert loop.tracker.phase == Phase.HOLDING
    reached = [u for u in loop.updates if u.outcome is not None][0]
    assert reached.outcome == Outcome.REACHED
    assert loop.true_error() > 5e-3                            # the plant is not the model
    assert reached.report.startswith("reached: predicted pose within 0.000")
    told = [r for r in loop.reports() if "measured tip" in r]     # once the first tip after settling is in
    assert told == [f"measured tip {loop.true_error() * 1e3:.3f} mm off the plan while the model's pose is held "
                    f"(tip_feedback model; predicted 0.000 mm)"]
    assert loop.updates[-1].measured_error == pytest.approx(loop.true_error(), rel=1e-9)


def test_a_model_20_percent_off_converges_on_the_measured_tip():
    loop = Loop(TipFeedback.MEASURED, (8e3, 6e3))
    loop.run(4.0)
    outcomes = [u.outcome for u in loop.updates if u.outcome is not None]
    assert outcomes == [Outcome.REACHED], loop.reports()
    assert loop.true_error() <= 1e-3
    assert 1 <= loop.tracker.trims <= 5
    # The trims found the plant's pressures (the target is the plant's tip there), not the model's.
    assert loop.pressures["seg0"] == pytest.approx(8e3, rel=0.05)
    assert loop.pressures["seg1"] == pytest.approx(6e3, rel=0.05)
    assert any(r.startswith("trim 1: measured tip") for r in loop.reports())
    assert "reached: measured tip within" in loop.reports()[-1] and "model's prediction" in loop.reports()[-1]


def test_noisy_and_delayed_tips_do_not_make_the_hold_oscillate():
    """1 mm of noise per axis and 50 ms of latency: reached, then 10 s of hold without a trim (the
    criterion: the filtered measured tip stays inside the hold band widened by twice its noise)."""
    loop = Loop(TipFeedback.MEASURED, (8e3, 6e3), noise=1e-3, latency=0.05)
    loop.run(5.0)
    assert [u.outcome for u in loop.updates if u.outcome is not None] == [Outcome.REACHED], loop.reports()
    trims, setpoints = loop.tracker.trims, dict(loop.pressures)
    loop.run(10.0)
    assert loop.tracker.hold_trims == 0 and loop.pressures == setpoints and loop.tracker.trims == trims
    assert loop.true_error() <= 1e-3 + 3 * 1e-3 * math.sqrt(3) * 0.16      # tolerance + the filtered noise


def test_tips_that_stop_mid_hold_are_reported_the_hold_stays_on_the_model_and_resumes_on_the_tip():
    loop = Loop(TipFeedback.MEASURED, (8e3, 6e3))
    loop.run(4.0)
    assert loop.tracker.phase == Phase.HOLDING and loop.true_error() <= 1e-3
    held = dict(loop.pressures)
    loop.tips_on = False
    updates = loop.run(1.0)
    stale = [u.report for u in updates if u.report]
    assert len(stale) == 1 and stale[0].startswith("holding on the model: tip measurements stale"), stale
    first = next(i for i, u in enumerate(updates) if u.report)
    assert first * 0.01 <= 0.2 + 0.02                       # within tip_timeout of the last tip
    assert loop.tracker.health(loop.t)[0] is Level.WARN and "holding on the model" in loop.tracker.health(loop.t)[1]
    assert loop.pressures == held                          # the model does not drag the pressures back to its plan
    assert all(u.phase == Phase.HOLDING and u.outcome is None for u in updates)
    loop.tips_on = True
    updates = loop.run(1.0)
    back = [u.report for u in updates if u.report]
    assert len(back) == 1 and back[0].startswith("holding: tip measurements back"), back
    assert loop.tracker.health(loop.t)[0] is Level.OK


def test_an_error_the_trims_cannot_remove_asks_for_a_re_plan_then_is_reported_approximate():
    """The plant's seg1 bends the other way (its fibers are listed from 90 deg on): no pressure of this
    pattern puts the tip on the target, the trims stall."""
    angles = tuple(a + math.pi / 2 for a in ARM.segments[1].fiber_angles)
    turned = [ARM.segments[0], dataclasses.replace(ARM.segments[1], fiber_angles=angles)]
    loop = Loop(TipFeedback.MEASURED, (8e3, 6e3), plant_segments=ARM.segments, replans_left=1)
    loop.target = arm_tip(PLANT_OGDEN, turned, (8e3, 6e3))          # a target of another pattern
    loop.tracker.planned_points = loop.target[None, :3, 3]
    loop.run(5.0, until_replan=True)
    replans = [u for u in loop.updates if u.replan]
    assert replans and replans[0].measured_error > 1e-3 and "re-planning: measured tip" in replans[0].report
    assert loop.tracker.phase == Phase.SETTLING          # the node re-plans; nothing is held meanwhile
    assert all(u.outcome is None for u in loop.updates)
    none_left = Loop(TipFeedback.MEASURED, (8e3, 6e3), replans_left=0)
    none_left.target = loop.target
    none_left.tracker.planned_points = loop.target[None, :3, 3]
    none_left.run(5.0)
    [held] = [u for u in none_left.updates if u.outcome is not None]
    assert held.outcome == Outcome.ACHIEVABLE and "after 0 re-plan(s)" in held.report
    assert not any(u.replan for u in none_left.updates)


def test_with_no_tip_at_all_the_plan_is_held_on_the_model_and_says_so():
    loop = Loop(TipFeedback.MEASURED, (8e3, 6e3))
    loop.tips_on = False
    loop.run(6.0)
    [held] = [u for u in loop.updates if u.outcome is not None]
    assert held.outcome == Outcome.ON_MODEL and "no fresh tip measurement within execution_timeout" in held.report
    assert any(r.startswith("settling on the model: no tip measurement yet") for r in loop.reports())
