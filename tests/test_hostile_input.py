"""Hostile and careless input at the boundaries: malformed plans (from the network and
from disk) and garbage re-plan requests are refused with the field named, and the nodes
keep answering."""

import dataclasses
import math
import time

import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter

from conftest import BAGS
from phev_core import topics
from phev_core.errors import InputError
from phev_core.node_support import make_executor
from phev_core.plan import load_plan, plan_from_msg
from phev_core.quasi_static import fit_quasi_static_model
from phev_core.vehicle import default_vehicle_path, load_vehicle
from phev_ecms.ecms_node import EcmsNode
from phev_msgs.msg import DischargePlan, PlantState, PowertrainCommand
from phev_msgs.srv import ComputePlan
from phev_planner.methods import compute_plan
from phev_planner.planner_node import PlannerNode
from phev_planner.scenario_route import fit_scenario_route

SCENARIO = BAGS / 'hilly_cd' / 'scenario.yaml'


@pytest.fixture(scope='module')
def plans():
    scenario, fit = fit_scenario_route(SCENARIO)
    model = fit_quasi_static_model(load_vehicle(default_vehicle_path()))
    return {method: compute_plan(model, fit.model, scenario.initial_soc, scenario.final_soc, method)
            for method in ('detailed', 'dp')}


def mutated(plan, **changes):
    msg = plan.to_msg(DischargePlan)
    for name, value in changes.items():
        setattr(msg, name, value)
    return msg


def malformed(plans):
    """(label, message, field the refusal must name) for each kind of bad plan seen."""
    detailed, dp = plans['detailed'], plans['dp']
    n = detailed.route.segments
    return [
        ('reference of 5 values', mutated(detailed, soc_reference=[0.4] * 5), 'soc_reference'),
        ('empty plan', DischargePlan(), 'segment_boundaries_m'),
        ('one-point SoC grid', mutated(dp, soc_grid=np.array([0.3], np.float32),
                                       cost_to_go=np.zeros(n + 1, np.float32)), 'soc_grid'),
        ('NaN lambda0', mutated(detailed, lambda0=math.nan), 'lambda0'),
        ('NaN in the reference', mutated(detailed, soc_reference=[math.nan] + [0.4] * n), 'soc_reference'),
        ('reference outside the SoC window', mutated(detailed, soc_reference=[1.7] * (n + 1)), 'soc_reference'),
        ('boundaries not increasing', mutated(detailed, segment_boundaries_m=[0.0] * (n + 1)), 'segment_boundaries_m'),
        ('cost-to-go of the wrong size', mutated(dp, cost_to_go=np.zeros(7, np.float32)), 'cost_to_go'),
        ('infinite cost-to-go', mutated(dp, cost_to_go=np.full((n + 1) * len(dp.soc_grid), np.inf, np.float32)),
         'cost_to_go'),
        ('unknown method', mutated(detailed, method=9), 'method'),
    ]


def test_every_malformed_plan_is_refused_naming_its_field(plans):
    window = (0.25, 0.9)
    for label, msg, field in malformed(plans):
        with pytest.raises(InputError) as error:
            plan_from_msg(msg, window)
        assert error.value.field == field, label
    for plan in plans.values():                       # and the good ones pass
        assert plan_from_msg(plan.to_msg(DischargePlan), window).method == plan.method


def test_a_malformed_plan_bag_is_refused_with_the_file_named(plans, tmp_path):
    good = plans['detailed']
    bad = dataclasses.replace(good, soc_reference=np.full(good.route.segments + 1, np.nan))
    path = bad.save(tmp_path / 'bad_plan')
    with pytest.raises(InputError, match=r'bad_plan: soc_reference = nan: not finite'):
        load_plan(path)


def spin(executor, condition, timeout=10.0):
    deadline = time.monotonic() + timeout
    while not condition() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.02)
    return condition()


@pytest.mark.parametrize('strategy', ['soc_reference', 'cost_to_go'])
def test_the_ecms_keeps_its_plan_and_keeps_answering_after_each_bad_plan(plans, strategy):
    good = plans['detailed' if strategy == 'soc_reference' else 'dp']
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        ecms = EcmsNode(context=context, parameter_overrides=[Parameter('strategy', value=strategy)])
        probe = rclpy.create_node('probe', context=context)
        plan_pub = probe.create_publisher(DischargePlan, topics.PLAN.name, topics.PLAN.qos_profile())
        state_pub = probe.create_publisher(PlantState, topics.STATE.name, topics.STATE.qos_profile())
        commands = []
        probe.create_subscription(PowertrainCommand, topics.COMMAND.name, commands.append, topics.COMMAND.qos_profile())
        executor = make_executor(context)
        executor.add_node(ecms)
        executor.add_node(probe)
        plan_pub.publish(good.to_msg(DischargePlan))
        assert spin(executor, lambda: ecms.plan is not None and state_pub.get_subscription_count() > 0)
        cases = [('good plan first', None, None)] + malformed(plans)
        for step, (label, msg, _) in enumerate(cases):
            if msg is not None:
                plan_pub.publish(msg)
                spin(executor, lambda: False, timeout=0.2)
            state = PlantState(step=step, soc=0.38, speed_mps=12.0, gear=3, motor_speed_radps=130.0,
                               wheel_torque_demand_nm=250.0, position_m=1000.0 + 10 * step)
            state.header.stamp.sec = step + 1
            state_pub.publish(state)
            answered = lambda: any(c.step == step for c in commands)
            # The first state goes out again, a little newer, each second until it is answered, as a
            # plant's stream would: the ECMS subscribes to states from a timer once its command
            # publisher has matched, and a state sent at that moment could be missed (on a loaded CI
            # machine no answer came in 60 s). The first answer may also wait for the compiled
            # core's compilation after a change.
            deadline, sent = time.monotonic() + (60.0 if step == 0 else 10.0), 1
            while not spin(executor, answered, timeout=1.0) and time.monotonic() < deadline:
                if step == 0:
                    state.header.stamp.nanosec += 1000
                    state_pub.publish(state)
                    sent += 1
            spin(executor, lambda: False, timeout=0.1)         # an answer to a copy still on its way
            answers = [c for c in commands if c.step == step]
            assert 1 <= len(answers) <= sent, f'{len(answers)} answers to {sent} states after: {label}'
            command = answers[-1]
            assert not command.fallback, f'{label}: {command.fallback_reason}'
            assert math.isfinite(command.equivalence_factor) and command.equivalence_factor <= 0.0
        assert ecms.plan.method == good.method                    # the last valid plan was kept
        assert any('plan refused' in text for text in ecms.logged)
        executor.shutdown()
        for node in (ecms, probe):        # no latched plan may outlive the test (other tests share the domain)
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_garbage_replan_requests_are_answered_and_the_plan_kept():
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        planner = PlannerNode(context=context, parameter_overrides=[Parameter('scenario', value=str(SCENARIO))])
        client_node = rclpy.create_node('client', context=context)
        client = client_node.create_client(ComputePlan, topics.COMPUTE_PLAN_SERVICE)
        executor = make_executor(context)
        executor.add_node(planner)
        executor.add_node(client_node)
        assert spin(executor, client.service_is_ready)
        kept = planner.plan
        for changes, words in (({'soc': math.nan}, 'soc = nan'), ({'position_m': math.nan}, 'position_m = nan'),
                               ({'position_m': 1e9}, 'position_m = 1000000000.0: not on the route'),
                               ({'final_soc': -3.0}, 'final_soc = -3.0'), ({'method': 7}, 'method = 7')):
            request = ComputePlan.Request(route_id='hilly_cd', method=0, position_m=5000.0, soc=0.36, final_soc=0.30)
            for name, value in changes.items():
                setattr(request, name, value)
            future = client.call_async(request)
            assert spin(executor, future.done, timeout=30)
            response = future.result()
            assert not response.success and words in response.message, response.message
            assert planner.plan is kept
        future = client.call_async(ComputePlan.Request(route_id='hilly_cd', method=0, position_m=5000.0,
                                                       soc=0.36, final_soc=0.30))
        assert spin(executor, future.done, timeout=30) and future.result().success    # still serving
        executor.shutdown()
        for node in (planner, client_node):
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def _raise_input_error(path):
    raise InputError(path, 'custom_data', ['a', 'list'], 'expected a mapping')


def test_an_input_error_in_a_worker_process_reaches_the_parent_as_its_line():
    """A bound worker's InputError used to end commute in BrokenProcessPool (the exception
    could not be unpickled); it now arrives whole, with its four parts."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context('spawn')) as pool:
        with pytest.raises(InputError) as error:
            pool.submit(_raise_input_error, '/bags/trip_9').result()
    assert str(error.value) == "/bags/trip_9: custom_data = ['a', 'list']: expected a mapping"
    assert (error.value.source, error.value.field, error.value.problem) == ('/bags/trip_9', 'custom_data',
                                                                          'expected a mapping')
