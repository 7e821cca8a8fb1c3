"""Per-segment inputs of the precomputations (Sec. 3): the route model's speed, grade and
travel time turned into wheel torque demand and shaft speeds with the quasi-static model,
plus the gear heuristic of Sec. 3.1 (highest gear that does not stall the engine when
driving as a conventional vehicle).
"""

from dataclasses import dataclass

import numpy as np

from phev_core.errors import InputError


@dataclass(frozen=True)
class SegmentInputs:
    positions_m: np.ndarray       # N+1 boundaries
    speed: np.ndarray             # N, m/s
    time: np.ndarray              # N, s
    wheel_torque: np.ndarray      # N, T_d (Eq. 1)
    wheel_speed: np.ndarray       # N, rad/s
    motor_speed: np.ndarray       # N, rad/s
    gear: np.ndarray              # N, 1..5 from the heuristic
    engine_speed: np.ndarray      # N, rad/s in that gear
    engine_usable: np.ndarray     # N, bool: engine speed within [idle, max]

    @property
    def count(self):
        return len(self.speed)


def segment_inputs(route, model):
    v = model.vehicle
    speed = route.speed
    demand = model.wheel_torque_demand(speed, route.acceleration, route.grade)
    wheel_speed = speed / v.wheel_radius
    motor_speed = wheel_speed * v.final_drive_ratio
    gear, engine_speed, usable = gear_heuristic(model, demand, motor_speed)
    return SegmentInputs(route.boundaries_m, speed, route.travel_time, demand, wheel_speed, motor_speed,
                         gear, engine_speed, usable)


def gear_heuristic(model, wheel_torque, motor_speed):
    """Highest gear whose engine speed is within [idle, max] and whose full-load torque
    meets the demand as a conventional car; else the highest gear within the speed range;
    gear 1 (engine unusable) when no gear keeps the engine above idle."""
    v = model.vehicle
    ratios, efficiencies = np.asarray(v.gear_ratios), np.asarray(v.gear_efficiencies)
    engine_speed = motor_speed[:, None] * ratios[None, :]                      # N x 5
    in_range = (engine_speed >= v.engine_idle_speed) & (engine_speed <= v.engine_max_torque.x[-1])
    eta_f = model.final_drive_efficiency(wheel_torque)
    needed = wheel_torque[:, None] / (eta_f[:, None] * v.final_drive_ratio * efficiencies[None, :] * ratios[None, :])
    strong = in_range & (model.engine_max_torque(engine_speed) >= needed)
    gear = np.ones(len(motor_speed), dtype=int)
    for index in range(len(ratios)):     # ascending: the last gear that qualifies wins
        gear = np.where(in_range[:, index], index + 1, gear)
    for index in range(len(ratios)):
        gear = np.where(strong[:, index], index + 1, gear)
    usable = in_range[np.arange(len(gear)), gear - 1]
    return gear, engine_speed[np.arange(len(gear)), gear - 1], usable


def check_feasible(model, inputs):
    """Raise InputError at the first segment whose demand exceeds the powertrain."""
    v = model.vehicle
    _, motor_max = model.motor_torque_limits(inputs.motor_speed)
    g = inputs.gear - 1
    engine_max = np.where(inputs.engine_usable, model.engine_max_torque(inputs.engine_speed), 0.0)
    eta_f = model.final_drive_efficiency(inputs.wheel_torque)
    capability = eta_f * v.final_drive_ratio * (motor_max + np.asarray(v.gear_efficiencies)[g]
                                                * np.asarray(v.gear_ratios)[g] * engine_max)
    short = np.flatnonzero(inputs.wheel_torque > capability + 1e-6)
    if short.size:
        k = int(short[0])
        raise InputError('route model', f'segment {k} at {inputs.positions_m[k]:.0f} m',
                         round(float(inputs.wheel_torque[k]), 1),
                         f"wheel torque demand exceeds the powertrain's {capability[k]:.1f} N m "
                         f"(speed {inputs.speed[k] * 3.6:.1f} km/h)")
