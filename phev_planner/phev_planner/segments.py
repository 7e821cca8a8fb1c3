"""Per-segment inputs of the precomputations (Sec. 3): the route model's speed, grade and
travel time turned into wheel torque demand and shaft speeds with the quasi-static model,
plus the gear heuristic of Sec. 3.1 (highest gear that does not stall the engine when
driving as a conventional vehicle).
"""

from dataclasses import dataclass, field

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
    clipped: np.ndarray = field(default_factory=lambda: np.zeros(0, int))   # demand clipped to the capability

    @property
    def count(self):
        return len(self.speed)


DEMAND_TOLERANCE = 0.15


def segment_inputs(route, model, tolerance=DEMAND_TOLERANCE):
    """Inputs of every segment; a demand up to ``tolerance`` above what the powertrain can
    give (engine and motor at full torque in the heuristic's gear, battery power limit) is
    clipped to it, as the car would accelerate a little slower there (the logged trips
    come from a stronger battery-electric car: on expressway_ab one 100 m entry ramp asks
    6 % more than this PHEV has); beyond that, InputError naming the segment."""
    v = model.vehicle
    speed = route.speed
    demand = model.wheel_torque_demand(speed, route.acceleration, route.grade)
    wheel_speed = speed / v.wheel_radius
    motor_speed = wheel_speed * v.final_drive_ratio
    gear, engine_speed, usable = gear_heuristic(model, demand, motor_speed)
    inputs = SegmentInputs(route.boundaries_m, speed, route.travel_time, demand, wheel_speed, motor_speed,
                           gear, engine_speed, usable)
    capability = powertrain_capability(model, inputs)
    short = np.flatnonzero(demand > capability * (1.0 + tolerance) + 1e-6)
    if short.size:
        k = int(short[0])
        raise InputError('route model', f'segment {k} at {inputs.positions_m[k]:.0f} m',
                         round(float(demand[k]), 1),
                         f"wheel torque demand exceeds the powertrain's {capability[k]:.1f} N m "
                         f"(speed {inputs.speed[k] * 3.6:.1f} km/h)")
    clipped = np.minimum(demand, capability)
    inputs_clipped = np.flatnonzero(clipped < demand)
    return SegmentInputs(route.boundaries_m, speed, route.travel_time, clipped, wheel_speed, motor_speed,
                         gear, engine_speed, usable, inputs_clipped)


def gear_heuristic(model, wheel_torque, motor_speed):
    """Highest gear whose engine speed is within [idle, max] and whose full-load torque
    meets the demand as a conventional car; where no gear does, the gear with the most
    engine torque at the wheels; gear 1 (engine unusable) when no gear keeps the engine
    between idle and its top speed."""
    v = model.vehicle
    ratios, efficiencies = np.asarray(v.gear_ratios), np.asarray(v.gear_efficiencies)
    engine_speed = motor_speed[:, None] * ratios[None, :]                      # N x 5
    in_range = (engine_speed >= v.engine_idle_speed) & (engine_speed <= v.engine_max_torque.x[-1])
    eta_f = model.final_drive_efficiency(wheel_torque)
    gain = efficiencies[None, :] * ratios[None, :]
    engine_wheel_torque = np.where(in_range, eta_f[:, None] * v.final_drive_ratio * gain
                                   * model.engine_max_torque(engine_speed), -np.inf)
    strong = engine_wheel_torque >= wheel_torque[:, None]
    highest_strong = len(ratios) - 1 - np.argmax(strong[:, ::-1], axis=1)
    gear = np.where(strong.any(axis=1), highest_strong, np.argmax(engine_wheel_torque, axis=1)) + 1
    usable = in_range[np.arange(len(gear)), gear - 1]
    return gear, engine_speed[np.arange(len(gear)), gear - 1], usable


def powertrain_capability(model, inputs):
    """Largest wheel torque with engine and motor at full torque in the segment's gear,
    the motor also within the battery's discharge power at the lowest SoC (Eq. 7)."""
    v = model.vehicle
    _, motor_max = model.motor_torque_limits(inputs.motor_speed)
    _, battery_max = model.battery_power_limits(v.soc_min)
    motor_max = np.minimum(motor_max, model.motor_torque_at_power(*model.motor_coefficients(inputs.motor_speed),
                                                                  battery_max - v.auxiliary_battery_power()))
    g = inputs.gear - 1
    engine_max = np.where(inputs.engine_usable, model.engine_max_torque(inputs.engine_speed), 0.0)
    return v.final_drive_efficiency * v.final_drive_ratio * (
        motor_max + np.asarray(v.gear_efficiencies)[g] * np.asarray(v.gear_ratios)[g] * engine_max)
