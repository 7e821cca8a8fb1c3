"""planner_node in-process: the latched plan reaches a late subscriber; the service re-plans."""

import time

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from conftest import BAGS
from phev_msgs.msg import DischargePlan
from phev_msgs.srv import ComputePlan
from phev_core.plan import plan_from_msg
from phev_core import topics
from phev_planner.planner_node import PlannerNode


@pytest.fixture
def ros():
    context = rclpy.Context()
    rclpy.init(context=context)
    planner = PlannerNode(context=context, parameter_overrides=[
        Parameter('scenario', value=str(BAGS / 'hilly_cd' / 'scenario.yaml')),
        Parameter('method', value='simplified')])
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(planner)
    yield context, planner, executor
    executor.shutdown()
    planner.destroy_node()
    rclpy.shutdown(context=context)


def spin_until(executor, condition, timeout=30.0):
    deadline = time.monotonic() + timeout
    while not condition() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    return condition()


def test_late_subscriber_gets_the_latched_plan(ros):
    context, planner, executor = ros
    spin_until(executor, lambda: False, timeout=0.5)        # the plan was published half a second ago
    listener = rclpy.create_node('late_ecms', context=context)
    executor.add_node(listener)
    received = []
    listener.create_subscription(DischargePlan, topics.PLAN.name, received.append, topics.PLAN.qos_profile())
    # this planner's plan (a node of an earlier test in this process may still be on the domain)
    mine = lambda: [m for m in received if m.method == DischargePlan.METHOD_CONVEX_SIMPLIFIED]
    assert spin_until(executor, mine)
    plan = plan_from_msg(mine()[0])
    assert plan.method == 'simplified' and plan.route_id == 'hilly_cd'
    assert plan.soc_reference[0] == pytest.approx(0.40) and plan.soc_reference[-1] >= 0.30 - 1e-6
    listener.destroy_node()


def test_service_replans_from_mid_route_and_keeps_the_plan_when_it_fails(ros):
    context, planner, executor = ros
    client_node = rclpy.create_node('replanner', context=context)
    executor.add_node(client_node)
    received = []
    client_node.create_subscription(DischargePlan, topics.PLAN.name, received.append, topics.PLAN.qos_profile())
    client = client_node.create_client(ComputePlan, topics.COMPUTE_PLAN_SERVICE)
    assert client.wait_for_service(timeout_sec=10.0)
    request = ComputePlan.Request(route_id='hilly_cd', method=DischargePlan.METHOD_CONVEX_DETAILED,
                                  position_m=7000.0, soc=0.36, final_soc=0.30)
    future = client.call_async(request)
    assert spin_until(executor, future.done)
    response = future.result()
    assert response.success, response.message
    plan = plan_from_msg(response.plan)
    assert plan.method == 'detailed' and 6800.0 < plan.route.boundaries_m[0] <= 7000.0
    assert plan.route.boundaries_m[-1] == pytest.approx(planner.route.boundaries_m[-1])
    assert plan.soc_reference[0] == pytest.approx(0.36)
    assert spin_until(executor, lambda: any(m.method == DischargePlan.METHOD_CONVEX_DETAILED for m in received))

    bad = ComputePlan.Request(route_id='hilly_cd', method=DischargePlan.METHOD_CONVEX_DETAILED,
                              position_m=12000.0, soc=0.31, final_soc=0.89)
    future = client.call_async(bad)
    assert spin_until(executor, future.done)
    response = future.result()
    assert not response.success and 'final_soc = 0.89' in response.message
    assert planner.plan.method == 'detailed' and planner.plan.route.boundaries_m[0] <= 7000.0   # kept
    wrong = ComputePlan.Request(route_id='elsewhere', method=0, position_m=0.0, soc=0.4, final_soc=0.3)
    future = client.call_async(wrong)
    assert spin_until(executor, future.done)
    assert not future.result().success and "route_id = 'elsewhere'" in future.result().message
    client_node.destroy_node()
