"""The ECMS's engine decision with a preview of the route ahead (ecms_core.preview_advantage):
the two-state DP against every engine sequence tried, on a prediction made here from the
rule the docstring states and Eq. 1 as the planning model writes it."""

import itertools
import math

import numpy as np
import pytest

from phev_core.quasi_static import fit_quasi_static_model
from phev_core.vehicle import default_vehicle_path, load_vehicle
from phev_ecms import ecms_core as core
from phev_ecms.ecms import ECMS

ROUTE = (np.array([0.0, 400.0, 900.0, 2500.0]), np.array([10.0, 22.0, 4.0, 16.0]), np.array([0.0, 12.0, 2.0, 40.0]))


@pytest.fixture(scope='module')
def model():
    return fit_quasi_static_model(load_vehicle(default_vehicle_path()))


def predicted_costs(model, ecms, settings, position, speed, gear, soc, lam, period):
    """Per predicted stage 1 .. H-1: (cost on, cost off) EUR over the stage."""
    v = model.vehicle
    positions, speeds, altitudes = ROUTE
    route_speed = lambda z: float(np.interp(z, positions, speeds))
    slope = lambda z: math.atan(np.diff(altitudes)[min(max(np.searchsorted(positions, z, 'right') - 1, 0), 2)]
                                / np.diff(positions)[min(max(np.searchsorted(positions, z, 'right') - 1, 0), 2)])
    stages = int(round(settings.horizon_s / period))
    gap = speed - route_speed(position)
    ends, z = [speed], position
    for j in range(1, stages + 1):
        ends.append(max(route_speed(z) + gap * math.exp(-j * period / settings.settle_s), 0.0))
        z += period * 0.5 * (ends[j] + ends[j - 1])
    metres = v.wheel_radius / v.final_drive_ratio
    z = position + period * 0.5 * (ends[0] + ends[1])
    costs = []
    for j in range(1, stages):
        mean = 0.5 * (ends[j] + ends[j + 1])
        grade = slope(z + 0.5 * period * mean)
        z += period * mean
        motor_speed = mean / metres
        engine_speed = motor_speed * v.gear_ratios[gear - 1]
        if gear > 1 and engine_speed < settings.downshift_speed:
            gear -= 1
        elif gear < len(v.gear_ratios) and engine_speed > settings.upshift_speed:
            gear += 1
        demand = float(model.wheel_torque_demand(mean, (ends[j + 1] - ends[j]) / period, grade))
        on = ecms.best_split(demand, motor_speed, gear, soc, lam, True)
        off = ecms.best_split(demand, motor_speed, gear, soc, lam, False)
        steps = period / 0.01
        costs.append((on.cost * steps if math.isfinite(on.cost) else core.PREVIEW_BEYOND_EUR,
                      off.cost * steps if off.feasible and math.isfinite(off.cost) else core.PREVIEW_BEYOND_EUR))
    return costs


def cheapest(costs, entering, start):
    """The least cost of the predicted stages over every engine sequence, entered in ``entering``."""
    best = math.inf
    for sequence in itertools.product((0, 1), repeat=len(costs)):
        states = (entering,) + sequence
        cost = sum(stage[1 - on] for stage, on in zip(costs, sequence))
        cost += start * sum(1 for a, b in zip(states, states[1:]) if b and not a)
        best = min(best, cost)
    return best


@pytest.mark.parametrize('position, speed, gear, lam', [(150.0, 12.0, 3, -5.0), (700.0, 25.0, 5, -3.0),
                                                         (880.0, 3.0, 1, -8.0), (2400.0, 16.0, 4, -1.0)])
def test_the_preview_prices_ending_the_period_on_as_every_engine_sequence_says(model, position, speed, gear, lam):
    settings = core.PreviewSettings(horizon_s=8.0, settle_s=6.0)
    ecms = ECMS(model, decision_period_s=1.0, preview=settings)
    law = core.law_data(core.LAW_SOC_REFERENCE, reference=([0.0, 1.0], [0.3, 0.3]), preview_route=ROUTE)
    soc = 0.45
    metres = model.vehicle.wheel_radius / model.vehicle.final_drive_ratio
    costs = predicted_costs(model, ecms, settings, position, speed, gear, soc, lam, 1.0)
    assert len(costs) == 7
    expected = cheapest(costs, 0, ecms.start_penalty) - cheapest(costs, 1, ecms.start_penalty)
    found = core.preview_advantage(ecms.data, law, position, speed / metres, gear, soc, lam, 0.0)  # no persistence
    assert found == pytest.approx(expected, rel=1e-9, abs=1e-12)
    # entering on can only save: a start is never cheaper than no start
    assert -1e-12 <= found <= ecms.start_penalty + 1e-12


def test_without_a_preview_or_a_route_the_decision_is_the_papers(model):
    """No horizon, or a law without a route model: the engine decision adds nothing."""
    for horizon, route in ((0.0, ROUTE), (8.0, None)):
        ecms = ECMS(model, decision_period_s=1.0, preview=core.PreviewSettings(horizon_s=horizon))
        paper = ECMS(model, decision_period_s=1.0)
        law = core.law_data(core.LAW_SOC_REFERENCE, lambda0=-5.0, reference=([0.0, 1.0], [0.3, 0.3]),
                            preview_route=route)
        for t in np.arange(0.0, 6.0, 0.01):
            args = (float(t), 100.0 + 10 * t, math.nan, math.nan, 300.0 + 200 * math.sin(t), 150.0, 3, 0.4)
            with_preview = core.ecms_controller(ecms.state, ecms.data, np.zeros(core.LAW_STATE_SLOTS), law, *args)
            without = core.ecms_controller(paper.state, paper.data, np.zeros(core.LAW_STATE_SLOTS), law, *args)
            assert with_preview == without


def test_a_climb_ahead_keeps_the_engine_on_that_the_paper_would_stop(model):
    """The car at 15 m/s on the flat in 4th, the engine running, 150 m before a 6 % climb: at
    a price where stopping the engine for the next second costs a little less than running
    it, the paper's ECMS stops it; the preview sees the climb, where running is cheaper, and
    keeps it on rather than pay a start; on a route that stays flat it stops it too."""
    lam, gear, soc = -5.0, 4, 0.45
    metres = model.vehicle.wheel_radius / model.vehicle.final_drive_ratio
    flat = float(model.wheel_torque_demand(15.0, 0.0, 0.0))
    paper = ECMS(model, decision_period_s=1.0)
    on, off = (paper.best_split(flat, 15.0 / metres, gear, soc, lam, engine) for engine in (True, False))
    assert off.cost < on.cost < off.cost + paper.start_penalty / 100.0     # per 10 ms step
    decisions = {}
    for name, climb, horizon in (('paper', 0.06, 0.0), ('preview, climb', 0.06, 30.0), ('preview, flat', 0.0, 30.0)):
        route = (np.array([0.0, 150.0, 3000.0]), np.full(3, 15.0), np.array([0.0, 0.0, climb * 2850.0]))
        law = core.law_data(core.LAW_SOC_REFERENCE, lambda0=lam, reference=([0.0, 1.0], [0.3, 0.3]),
                            preview_route=route)
        ecms = ECMS(model, decision_period_s=1.0, preview=core.PreviewSettings(horizon_s=horizon))
        ecms.state[core.E_ENGINE_ON] = 1.0
        decisions[name] = bool(core.ecms_controller(ecms.state, ecms.data, np.zeros(core.LAW_STATE_SLOTS), law, 0.0,
                                                    0.0, math.nan, math.nan, flat, 15.0 / metres, gear, soc)[0])
    assert decisions == {'paper': False, 'preview, climb': True, 'preview, flat': False}

