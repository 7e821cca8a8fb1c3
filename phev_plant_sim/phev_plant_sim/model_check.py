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


def model_along_plant(model, trip, controller, config=PlantConfig()):
    """Run ``trip`` on the plant with ``controller`` and the model along it (see module)."""
    vehicle = model.vehicle
    scalar = model.scalar()
    plant = Plant(vehicle, trip, config)
    dt = config.dt
    radius, final_drive = vehicle.wheel_radius, vehicle.final_drive_ratio
    idle, ratios = vehicle.engine_idle_speed, vehicle.gear_ratios
    aux = vehicle.auxiliary_battery_power()
    capacity_ah = vehicle.capacity_ah
    fuel = soc_drop = ah = 0.0
    initial_soc = plant.soc
    while True:
        state = plant.observe()
        if state.trip_finished:
            break
        soc, gear, was_on = plant.soc, plant.gear, plant.engine_on
        motor_speed = plant.speed / radius * final_drive
        plant.step(controller(state))
        if plant.engine_on:
            engine_speed = max(motor_speed * ratios[gear - 1], idle)
            fuel += scalar.fuel_rate(engine_speed, plant.engine_torque) * dt
            if not was_on:
                fuel += scalar.start_fuel_kg
        motor_torque = plant.last['motor_torque']
        idle_inverter = motor_torque == -plant.motor.spin_drag_torque(motor_speed)
        motor_power = 0.0 if idle_inverter else scalar.motor_power(motor_speed, motor_torque)
        rate = scalar.soc_rate(motor_power + aux, soc)
        if rate is None:                       # beyond the model's cell power: the plant's current
            rate = -plant.last['current'] / vehicle.cell_capacity_c
        soc_drop -= rate * dt
        ah += abs(rate) * dt * capacity_ah
    return ModelAgreement(plant.fuel_used, fuel, initial_soc - plant.soc, soc_drop, plant.ah_throughput, ah)
