"""The quasi-static model of Sec. 2 against the plant, along the plant's own trajectory.

Every strategy is planned on the quasi-static model and judged on the plant, so the gap
between the two is part of every figure. This drives the plant with a controller and,
step by step, evaluates the model at the plant's operating point (same speed, gear,
engine state and torques, same inverter state): the model's fuel (its convex fuel fit
plus the restart fuel per start) and its SoC change (Eq. 3 motor power, Eq. 9, Eqs. 8-11
with the affine OCV, at the plant's SoC). What remains is the model error itself: the
fuel envelope vs the map, the quadratic motor power vs the completed loss map, the
affine OCV vs the cell's curve.
"""

from dataclasses import dataclass

import numpy as np

from phev_plant_sim.plant import Plant, PlantConfig


@dataclass(frozen=True)
class ModelAgreement:
    plant_fuel_kg: float
    model_fuel_kg: float
    plant_soc_drop: float          # initial - final SoC
    model_soc_drop: float
    plant_ah_throughput: float
    model_ah_throughput: float

    @property
    def fuel_error(self):
        """Model fuel relative to the plant's (0 when the plant burnt none)."""
        return self.model_fuel_kg / self.plant_fuel_kg - 1.0 if self.plant_fuel_kg > 0 else 0.0

    @property
    def charge_error(self):
        """Model Ah throughput relative to the plant's."""
        return self.model_ah_throughput / self.plant_ah_throughput - 1.0 if self.plant_ah_throughput > 0 else 0.0


def model_along(model, motor, dt, motor_speed, gear, soc, was_on, engine_on, engine_torque, motor_torque,
                plant_current):
    """The model's fuel [kg], SoC drop and Ah throughput along a trajectory, one entry per
    plant step: at the step's start the motor speed, gear, SoC and engine state
    (``was_on``); over the step the engine state, engine torque, motor torque and cell
    current the plant applied. The inverter was idle where the motor torque is exactly
    the spin drag of ``motor`` (phev_core Motor) at that speed (its power is then 0)."""
    v = model.vehicle
    motor_speed, soc, engine_torque, motor_torque, plant_current = (
        np.asarray(a, float) for a in (motor_speed, soc, engine_torque, motor_torque, plant_current))
    engine_on, was_on = np.asarray(engine_on, bool), np.asarray(was_on, bool)
    ratios = np.asarray(v.gear_ratios)[np.clip(np.asarray(gear, int), 1, v.gear_count) - 1]
    engine_speed = np.maximum(motor_speed * ratios, v.engine_idle_speed)
    fuel = float(np.sum(np.where(engine_on, model.fuel_rate(engine_speed, engine_torque), 0.0)) * dt
                 + np.sum(engine_on & ~was_on) * model.start_fuel_kg)
    idle = motor_torque == -motor.spin_drag_torque_many(motor_speed)
    power = np.where(idle, 0.0, model.motor_power(motor_speed, motor_torque)) + v.auxiliary_battery_power()
    rate = model.soc_rate(power, soc)
    rate = np.where(np.isfinite(rate), rate, -plant_current / v.cell_capacity_c)   # beyond the model's cell power
    return fuel, float(-np.sum(rate) * dt), float(np.sum(np.abs(rate)) * dt * v.capacity_ah)


def model_along_states(model, motor, dt, states):
    """The model along a run given as its states, one per step (arrays named as the PlantState
    fields: speed_mps, gear, soc, engine_on, engine_torque_nm, motor_torque_nm,
    battery_current_a; a run bag's /phev/plant/state or ``simulate``'s trace at every
    step): the step from state k to k+1 at state k's speed, gear, SoC and engine state
    with state k+1's engine state, torques and current. Returns (model fuel kg, model net
    SoC drop, model Ah, plant net SoC drop)."""
    v = model.vehicle
    motor_speed = np.asarray(states['speed_mps'], float) / v.wheel_radius * v.final_drive_ratio
    engine_on = np.asarray(states['engine_on']) > 0
    soc = np.asarray(states['soc'], float)
    fuel, soc_drop, ah = model_along(
        model, motor, dt, motor_speed[:-1], np.asarray(states['gear'])[:-1].astype(int), soc[:-1], engine_on[:-1],
        engine_on[1:], np.asarray(states['engine_torque_nm'])[1:], np.asarray(states['motor_torque_nm'])[1:],
        np.asarray(states['battery_current_a'])[1:])
    return fuel, soc_drop, ah, float(soc[0] - soc[-1])


def model_along_plant(model, trip, controller, config=PlantConfig()):
    """Run ``trip`` on the plant with ``controller`` and the model along it (see module)."""
    plant = Plant(model.vehicle, trip, config)
    radius, final_drive = model.vehicle.wheel_radius, model.vehicle.final_drive_ratio
    columns = {name: [] for name in ('motor_speed', 'gear', 'soc', 'was_on', 'engine_on', 'engine_torque',
                                     'motor_torque', 'plant_current')}
    initial_soc = plant.soc
    while True:
        state = plant.observe()
        if state.trip_finished:
            break
        columns['motor_speed'].append(plant.speed / radius * final_drive)
        columns['gear'].append(plant.gear)
        columns['soc'].append(plant.soc)
        columns['was_on'].append(plant.engine_on)
        plant.step(controller(state))
        columns['engine_on'].append(plant.engine_on)
        columns['engine_torque'].append(plant.engine_torque)
        columns['motor_torque'].append(plant.last['motor_torque'])
        columns['plant_current'].append(plant.last['current'])
    fuel, soc_drop, ah = model_along(model, plant.motor, config.dt, **columns)
    return ModelAgreement(plant.fuel_used, fuel, initial_soc - plant.soc, soc_drop, plant.ah_throughput, ah)
