"""The plant's physics as DP stages: what the hindsight bound is computed on.

A bound must bound what the plant does, so it cannot be computed on the quasi-static
planning model (Sec. 2): that model books charge differently from the plant (its fitted
motor power, affine OCV and convex fuel envelope), and a causal controller in the plant
could then beat the "bound". The DP needs no convexity, so here each stage's controls are
costed with the plant's own component models (phev_core.components, the maps the plant
steps on) and the plant's rules (phev_plant_sim.plant's docstring):

- fuel: the scaled 2-D fuel map with the idle completion (bilinear, as the plant); an
  engine start costs the restart fuel (the DP's start cost);
- clutch: closed at or above idle in gear; in first gear below idle it slips (the engine
  holds idle speed and transmits its torque), so the engine can idle at a standstill;
- motor: the completed loss map; a zero torque command idles the inverter (no electric
  power, the spin loss drags the shaft), a control of its own with the engine off (the
  brakes take the rest of a braking demand) and with the engine on (the engine meets
  the demand plus the drag);
- battery: the cell's nonlinear OCV curve in Eq. 10, the cell current limits, the aux load
  through the converter (Eq. 9) always supplied; the final cost prices the charge left
  at the OCV's own energy integral;
- at a standstill (a stage whose speed is zero) the brakes hold the car: no demand.

The freedoms the bound keeps that a causal controller in the plant lacks: knowledge of the
whole trip, decisions each 1 s stage (the ECMS decides the engine state every 2 s), torque
without the engine's 0.1 s lag, and the logged speed itself (the plant's driver follows it
with a small error). Its gear each second is a freedom too unless ``gear_schedule`` holds
it to the plant's shift schedule (phev_plant_sim.replay.gear_schedule), as the bound does:
no controller in the plant chooses its gear.
"""

import numpy as np

from phev_core.components import cell_current_many
from phev_core.quasi_static import FUEL_PRICE_EUR_PER_KG, component_models


class PlantPhysics:
    """DP stage physics from the plant's components (module docstring); the interface of
    phev_planner.dp.ModelPhysics."""

    def __init__(self, vehicle, gear_schedule=None):
        self.vehicle = vehicle
        # per stage the one gear the engine may run in (1-based), None: any gear
        self.gear_schedule = None if gear_schedule is None else np.asarray(gear_schedule, dtype=np.int64)
        self.engine, self.motor, self.battery = component_models(vehicle)
        # n Q times the OCV's integral on a fine grid (exact at the curve's own points)
        soc = np.union1d(np.linspace(0.0, 1.0, 10001), self.battery.ocv_curve.x_array)
        ocv = self.battery.ocv_curve.many(soc)
        integral = np.concatenate(([0.0], np.cumsum(0.5 * (ocv[1:] + ocv[:-1]) * np.diff(soc))))
        self._energy_soc = soc
        self._energy = vehicle.cells_in_series * vehicle.cell_capacity_c * integral

    def ocv(self, soc):
        return self.battery.ocv_curve.many(soc)

    def stored_energy(self, soc):
        return np.interp(soc, self._energy_soc, self._energy)

    def cell_current(self, battery_power, soc):
        v = self.vehicle
        return cell_current_many(self.ocv(soc), battery_power, v.cells_in_series, v.cell_resistance)

    def _motor_limits(self, speed):
        motor = self.motor
        beyond = speed > motor.max_speed
        return (np.where(beyond, 0.0, motor.min_torque_curve.many(speed)),
                np.where(beyond, 0.0, motor.max_torque_curve.many(speed)))

    def controls(self, inp, torque_levels):
        """Per stage: engine off with the inverter active or idle; per gear, the engine on at
        ``torque_levels`` torques from 0 to full load with the motor taking the rest, and
        the engine on with the inverter idle (the engine meets the demand and the drag); with
        a gear schedule, the engine runs in the stage's scheduled gear only."""
        v, engine, motor = self.vehicle, self.engine, self.motor
        n = inp.count
        schedule = self.gear_schedule
        if schedule is not None and schedule.shape != (n,):
            raise ValueError(f"gear schedule of {schedule.size} stages for {n} stages")
        speed = inp.motor_speed
        demand = np.where(inp.speed > 0.0, inp.wheel_torque, 0.0)        # at a standstill the brakes hold
        braking = demand < 0.0
        eta_f = np.where(demand >= 0.0, v.final_drive_efficiency, 1.0 / v.final_drive_efficiency)
        shaft = demand / (eta_f * v.final_drive_ratio)
        motor_min, motor_max = self._motor_limits(speed)
        drag = motor.spin_drag_torque_many(speed)
        columns = []          # (engine on, gear, engine speed, engine torque, motor torque, inverter idle, feasible)

        def add(on, gear, engine_speed, engine_torque, motor_torque, idle, feasible):
            columns.append((np.full(n, float(on)), np.broadcast_to(gear, (n,)).astype(float), engine_speed,
                            engine_torque, motor_torque, np.broadcast_to(idle, (n,)), feasible))

        zeros = np.zeros(n)
        # engine off, inverter active: the motor meets the demand, the brakes what regen cannot
        off_motor = np.maximum(shaft, motor_min)
        add(0, inp.gear, zeros, zeros, off_motor, False, off_motor <= motor_max + 1e-9)
        # engine off, inverter idle: coasting or braking on the spin drag and the brakes
        add(0, inp.gear, zeros, zeros, -drag, True, shaft <= -drag + 1e-9)
        idle_speed = v.engine_idle_speed
        levels = np.linspace(0.0, 1.0, torque_levels)
        for g, (ratio, efficiency) in enumerate(zip(v.gear_ratios, v.gear_efficiencies)):
            gear_speed = speed * ratio
            slipping = (g == 0) & (gear_speed < idle_speed)               # a launch in first gear
            engine_speed = np.where(slipping, idle_speed, gear_speed)
            usable = (engine_speed >= idle_speed) & (engine_speed <= engine.max_speed)
            full = np.where(usable, engine.max_torque_curve.many(engine_speed), 0.0)
            gain = efficiency * ratio
            if schedule is not None:
                usable = usable & (schedule == g + 1)
            for level in levels:
                engine_torque = level * full
                motor_torque = shaft - gain * engine_torque
                motor_torque = np.where(braking, np.maximum(motor_torque, motor_min), motor_torque)
                add(1, g + 1, engine_speed, engine_torque, motor_torque, False,
                    usable & (motor_torque >= motor_min - 1e-9) & (motor_torque <= motor_max + 1e-9))
            # inverter idle: the engine alone (at zero torque where the demand is a braking one)
            engine_torque = np.maximum((shaft + drag) / gain, 0.0)
            add(1, g + 1, engine_speed, engine_torque, -drag, True, usable & (engine_torque <= full + 1e-9))

        on, gear, engine_speed, engine_torque, motor_torque, idle, feasible = (np.array(c).T for c in zip(*columns))
        idle = idle.astype(bool)
        fuel_rate = np.where(on > 0, engine.fuel_map.many(engine_speed, engine_torque), 0.0)
        motor_power = np.where(idle, 0.0, motor.electric_power_many(speed[:, None], motor_torque))
        battery_power = motor_power + v.auxiliary_battery_power()
        return dict(on=on, gear=gear.astype(int), engine_torque=engine_torque, motor_torque=motor_torque,
                    feasible=feasible.astype(bool), fuel_cost=FUEL_PRICE_EUR_PER_KG * inp.time[:, None] * fuel_rate,
                    fuel_rate=fuel_rate, battery_power=battery_power, inverter_idle=idle)
