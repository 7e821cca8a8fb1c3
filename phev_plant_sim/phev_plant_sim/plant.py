"""The forward plant: the "real car" every strategy is judged on (paper Sec. 5, the role
Autonomie plays there).

Time-stepped at 100 Hz (explicit Euler; the fastest dynamics, the engine torque lag of
0.1 s, is resolved by 10 steps). Per step k:

1. ``observe()`` gives the state at k: the driver's wheel-torque demand (PI on the speed
   error with feed-forward of the reference's road load and acceleration), the gear of
   the shift schedule, battery and engine state, accumulated figures.
2. The controller answers with a ``Command`` (engine on/off, engine and motor torque).
3. ``step(command)`` enforces every physical limit whatever was commanded, records what
   it had to correct (PlantState FAULT_* bits), and integrates to k+1.

Physics and rules (all limits hold in every step):
- engine: clutch closed when on and the gear's engine speed is at or above idle; in first
  gear below idle it slips (a launch: the engine holds idle speed and transmits its
  torque, the slip power is lost in the clutch); off, no torque and no fuel. Torque
  follows the reference with a first-order lag, within [0, full load]. Fuel from the
  scaled 2-D map.
- motor: torque within its speed-dependent limits; electric power from the loss map.
- battery: nonlinear cell OCV, constant resistance, cell current within [I_min, I_max];
  no discharge of the motor below soc_min and no charging above soc_max: the motor
  torque is reduced until the battery power meets the limit, and where even zero torque
  would draw power (the spin loss), the inverter idles and the spin loss drags on the
  driveline instead. The auxiliary load is always supplied, so at soc_min the SoC drops
  by the aux drain only, moving or not.
- wheels: Eq. 2 with the sign-dependent final-drive efficiency; when the driver brakes
  (negative demand), friction brakes add what the powertrain does not; a positive demand
  the powertrain cannot meet is a shortfall (flagged; the car follows as closely as its
  limits allow).
- vehicle: m_e dv/dt = F_wheel - F_aero - F_roll - F_grade; it does not roll backwards.
- limp-home rule (invalid command: NaN/inf torque, or none): the last valid command is
  held; before any valid command, the engine off and the motor meeting the demand.
"""

import math
from dataclasses import dataclass, field

from phev_core.command import Command
from phev_core.components import Battery, Engine, Motor
from phev_core.quasi_static import energy_cost_eur
from phev_core.road import GradeProfile, SpeedReference

GRAVITY = 9.81
# Lower heating value of the fuel the engine map was measured with (ADVISOR FC_SI95: 42.6 kJ/g)
FUEL_LHV_J_PER_KG = 42.6e6

FAULT_COMMAND_NOT_FINITE = 1
FAULT_COMMAND_CLIPPED = 2
FAULT_COMMAND_STALE = 4
FAULT_COMMAND_TIMEOUT = 8
FAULT_BATTERY_LIMIT = 16
FAULT_SPEED_SHORTFALL = 32


@dataclass(frozen=True)
class PlantConfig:
    """Plant and driver settings that are not vehicle data (documented defaults)."""

    dt: float = 0.01
    initial_soc: float = 0.85
    # Driver PI on the speed error, in wheel torque: 3000 N m per m/s is ~1.7 m/s^2 per
    # m/s of error for this car; the integral removes steady errors on grades.
    driver_kp: float = 3000.0
    driver_ki: float = 600.0
    driver_integral_limit: float = 1500.0     # N m: anti-windup clamp of the I part
    # Shift schedule with hysteresis (engine speed in the current / next gear)
    upshift_speed: float = 230.0              # rad/s (~2200 rpm)
    downshift_speed: float = 110.0            # rad/s (~1050 rpm)
    kickdown_speed: float = 450.0             # rad/s: highest engine speed a kick-down may give
    grade_smoothing_m: float = 300.0
    shortfall_tolerance_nm: float = 5.0
    # An extra auxiliary load over a time window (climate control in a traffic jam, Sec. 6):
    # (start s, end s, power W) or None
    extra_aux: tuple = None


@dataclass
class PlantSnapshot:
    """The plant's state at one step, named as in phev_msgs/PlantState."""

    step: int
    time_s: float
    position_m: float
    speed_mps: float
    speed_reference_mps: float
    acceleration_mps2: float
    grade_rad: float
    wheel_torque_demand_nm: float
    soc: float
    battery_current_a: float
    battery_voltage_v: float
    battery_power_w: float
    engine_on: bool
    gear: int
    engine_speed_radps: float
    engine_torque_nm: float
    motor_speed_radps: float
    motor_torque_nm: float
    brake_torque_nm: float
    fuel_rate_kgps: float
    fuel_used_kg: float
    ah_throughput_ah: float
    engine_starts: int
    fault_flags: int
    fault_count: int
    trip_finished: bool


@dataclass
class EnergyLedger:
    """Energy [J] into and out of the car over the trip, by where it went."""

    fuel_chemical: float = 0.0
    battery_chemical: float = 0.0   # n_c * Voc * I dt: > 0 when discharged
    engine_loss: float = 0.0
    battery_resistive_loss: float = 0.0
    aux_and_converter: float = 0.0
    motor_loss: float = 0.0
    clutch_loss: float = 0.0
    gearbox_loss: float = 0.0
    final_drive_loss: float = 0.0
    brake_dissipation: float = 0.0
    aero_loss: float = 0.0
    rolling_loss: float = 0.0
    climbing_work: float = 0.0      # m g sin(theta) dz
    kinetic_change: float = 0.0

    @property
    def supplied(self):
        return self.fuel_chemical + self.battery_chemical

    @property
    def accounted(self):
        return (self.engine_loss + self.battery_resistive_loss + self.aux_and_converter + self.motor_loss
                + self.clutch_loss + self.gearbox_loss + self.final_drive_loss + self.brake_dissipation + self.aero_loss
                + self.rolling_loss + self.climbing_work + self.kinetic_change)


@dataclass
class TripResult:
    """Figures of a whole simulated trip (the paper's Table 3 columns and more)."""

    duration_s: float
    distance_m: float
    fuel_kg: float
    ah_throughput: float
    mean_c_rate: float
    final_soc: float
    engine_starts: int
    speed_rms_error_mps: float
    shortfall_steps: int
    fault_steps: int
    fault_count: int
    energy: EnergyLedger
    electric_energy_j: float        # battery terminal energy out (net)
    cost_eur: float                 # energy_cost_eur: fuel + net battery energy
    trace: dict = field(default_factory=dict)


class Plant:
    def __init__(self, vehicle, trip, config=PlantConfig()):
        self.vehicle, self.trip, self.config = vehicle, trip, config
        self.engine = Engine(vehicle, vehicle.engine_idle_speed, vehicle.engine_torque_lag)
        self.motor = Motor(vehicle, vehicle.motor_max_speed)
        self.battery = Battery(vehicle)
        self.reference = SpeedReference(trip, config.dt)
        self.road = GradeProfile(trip, smoothing_m=config.grade_smoothing_m)
        self.steps = self.reference.steps
        v = vehicle
        self._m, self._me, self._rw = v.mass, v.equivalent_mass, v.wheel_radius
        self._drag = 0.5 * v.air_density * v.drag_coefficient * v.frontal_area
        self._fr, self._rf, self._eta_f = v.rolling_resistance, v.final_drive_ratio, v.final_drive_efficiency
        self._gear_ratio, self._gear_eff = list(v.gear_ratios), list(v.gear_efficiencies)
        self._base_aux = v.auxiliary_battery_power()
        self._aux = self._base_aux
        self._gears = v.gear_count
        self._capacity_ah = v.capacity_ah
        self.reset()

    def reset(self):
        c = self.config
        self.k = 0
        self.position = 0.0
        self.speed = self.reference.speed[0]
        self.soc = c.initial_soc
        self.gear = 1
        self.engine_on = False
        self.engine_torque = 0.0
        self.driver_integral = 0.0
        self.last_valid = None
        self.fuel_used = 0.0
        self.ah_throughput = 0.0
        self.engine_starts = 0
        self.fault_count = 0
        self.fault_steps = 0
        self.shortfall_steps = 0
        self.fault_flags = 0
        self.squared_speed_error = 0.0
        self.ledger = EnergyLedger()
        self.electric_energy = 0.0
        self.last = dict(current=0.0, voltage=self.battery.cells * self.battery.ocv(self.soc), power=0.0,
                         motor_torque=0.0, brake=0.0, fuel_rate=0.0, acceleration=0.0)
        self.demand = 0.0
        self._kicked_down = False
        self._update_gear()
        self._update_demand()

    # --- driver and gearbox: evaluated for the state at step k ----------------------
    def _update_gear(self):
        """Shift schedule on engine speed with hysteresis, plus kick-down: shift down when
        the demand exceeds what engine and motor can give in this gear and the lower gear
        keeps the engine below ``kickdown_speed`` (the controller does not choose gears)."""
        c = self.config
        motor_speed = self.speed / self._rw * self._rf
        gear = self.gear
        engine_speed = motor_speed * self._gear_ratio[gear - 1]
        kickdown = False
        if gear > 1 and self.demand > 0.0 and motor_speed * self._gear_ratio[gear - 2] < c.kickdown_speed:
            motor_max = self.motor.max_torque(motor_speed) if self.soc > self.battery.soc_min else 0.0
            capability = self._eta_f * self._rf * (
                motor_max + self._gear_eff[gear - 1] * self._gear_ratio[gear - 1] * self.engine.max_torque(engine_speed))
            kickdown = self.demand > capability
        if kickdown or (gear > 1 and engine_speed < c.downshift_speed):
            gear -= 1
        elif gear < self._gears and engine_speed > c.upshift_speed and not self._kicked_down:
            gear += 1
        self._kicked_down = kickdown
        self.gear = gear

    def _update_demand(self):
        c = self.config
        k = min(self.k, self.steps - 1)
        v_ref, a_ref = self.reference.speed[k], self.reference.acceleration[k]
        grade = self.road.at(self.position)
        rolling = self._m * GRAVITY * self._fr * math.cos(grade) if v_ref > 0.0 or self.speed > 0.0 else 0.0
        feed_forward = self._rw * (self._drag * v_ref * v_ref + rolling + self._m * GRAVITY * math.sin(grade)
                                   + self._me * a_ref)
        error = v_ref - self.speed
        self.demand = feed_forward + c.driver_kp * error + self.driver_integral
        self.grade = grade

    def observe(self):
        k = min(self.k, self.steps - 1)
        last = self.last
        wheel_speed = self.speed / self._rw
        return PlantSnapshot(
            step=self.k, time_s=self.k * self.config.dt, position_m=self.position, speed_mps=self.speed,
            speed_reference_mps=self.reference.speed[k], acceleration_mps2=last['acceleration'],
            grade_rad=self.grade, wheel_torque_demand_nm=self.demand, soc=self.soc,
            battery_current_a=last['current'], battery_voltage_v=last['voltage'], battery_power_w=last['power'],
            engine_on=self.engine_on, gear=self.gear,
            engine_speed_radps=self._engine_speed(wheel_speed), engine_torque_nm=self.engine_torque,
            motor_speed_radps=wheel_speed * self._rf, motor_torque_nm=last['motor_torque'],
            brake_torque_nm=last['brake'], fuel_rate_kgps=last['fuel_rate'], fuel_used_kg=self.fuel_used,
            ah_throughput_ah=self.ah_throughput, engine_starts=self.engine_starts,
            fault_flags=self.fault_flags, fault_count=self.fault_count, trip_finished=self.finished)

    @property
    def finished(self):
        return self.k >= self.steps - 1

    def _engine_speed(self, wheel_speed):
        if not self.engine_on:
            return 0.0
        return max(wheel_speed * self._rf * self._gear_ratio[self.gear - 1], self.engine.idle_speed)

    # --- one integration step ---------------------------------------------------------
    def limp_home_command(self):
        """Engine off, the motor meeting the driver's demand (clipped by step())."""
        return Command(False, 0.0, self.demand / (self._rf * (self._eta_f if self.demand >= 0 else 1.0 / self._eta_f)))

    def step(self, command, extra_faults=0):
        """Apply ``command`` within every limit and integrate from step k to k+1, in the
        named phases below (each enforces its own limits and returns the fault bits it set)."""
        command, flags = self._accept_command(command, extra_faults)
        self._update_aux()
        v0 = self.speed
        wheel_speed = v0 / self._rw
        motor_speed = wheel_speed * self._rf
        engine = self._engine_phase(command, motor_speed)
        flags |= engine[-1]
        electric = self._motor_and_battery_phase(command, motor_speed)
        flags |= electric[-1]
        wheels = self._wheels_phase(engine, electric[0])
        flags |= wheels[-1]
        motion = self._longitudinal_phase(wheels[3], v0)
        self._book_ledger(engine, electric, wheels, motion, v0, wheel_speed, motor_speed)
        self._advance(engine, electric, wheels, motion, v0, flags)
        return flags

    def _accept_command(self, command, extra_faults):
        """The limp-home rule: a missing or non-finite command is replaced by the last valid
        one (or, before any, by ``limp_home_command``)."""
        flags = extra_faults
        if command is None or not (math.isfinite(command.engine_torque_nm) and math.isfinite(command.motor_torque_nm)):
            if command is not None:
                flags |= FAULT_COMMAND_NOT_FINITE
            command = self.last_valid or self.limp_home_command()
        else:
            self.last_valid = command
        return command, flags

    def _update_aux(self):
        """The auxiliary load of this step (Eq. 9), with the disturbance's extra load in its window."""
        if self.config.extra_aux is not None:
            start, end, power = self.config.extra_aux
            inside = start <= self.k * self.config.dt < end
            self._aux = self._base_aux + (self.vehicle.auxiliary_battery_power(power) if inside else 0.0)

    def _engine_phase(self, command, motor_speed):
        """Engine start/stop, clutch, torque lag within full load, fuel from the map.
        Returns (speed, torque, fuel rate, clutch closed, gear engine speed, ratio, gearbox efficiency, faults)."""
        flags = 0
        dt = self.config.dt
        ratio, eta_gb = self._gear_ratio[self.gear - 1], self._gear_eff[self.gear - 1]
        starting = command.engine_on and not self.engine_on
        if starting:
            self.engine_starts += 1
        self.engine_on = bool(command.engine_on)
        gear_engine_speed = motor_speed * ratio
        # the clutch transmits when the engine runs: closed at or above idle in gear, slipping
        # in first gear below it (a launch: the engine holds idle speed, the slip is lost as heat)
        clutch_closed = self.engine_on and (gear_engine_speed >= self.engine.idle_speed or self.gear == 1)
        if clutch_closed:
            engine_speed = max(gear_engine_speed, self.engine.idle_speed)
            limit = self.engine.max_torque(engine_speed)
            target = command.engine_torque_nm
            if target < 0.0 or target > limit:
                flags |= FAULT_COMMAND_CLIPPED
                target = min(max(target, 0.0), limit)
            lag = self.engine.torque_lag_s
            self.engine_torque += (target - self.engine_torque) * (dt / (lag + dt))
            self.engine_torque = min(self.engine_torque, limit)
        else:
            engine_speed = self.engine.idle_speed if self.engine_on else 0.0
            self.engine_torque = 0.0
        engine_torque = self.engine_torque
        fuel_rate = self.engine.fuel_rate(engine_speed, engine_torque) if self.engine_on else 0.0
        if starting:
            fuel_rate += self.engine.start_fuel_kg / dt    # the restart's fuel, burnt within this step
        return engine_speed, engine_torque, fuel_rate, clutch_closed, gear_engine_speed, ratio, eta_gb, flags

    def _motor_and_battery_phase(self, command, motor_speed):
        """Motor torque within its limits, battery power within Eq. 7 and the SoC limits (the
        motor torque is reduced until it is), cell current. Returns (motor torque, motor
        electric power, cell current, battery power, OCV, faults)."""
        flags = 0
        motor_torque = command.motor_torque_nm
        t_min, t_max = self.motor.min_torque(motor_speed), self.motor.max_torque(motor_speed)
        if motor_torque < t_min or motor_torque > t_max:
            flags |= FAULT_COMMAND_CLIPPED
            motor_torque = min(max(motor_torque, t_min), t_max)
        battery = self.battery
        ocv = battery.ocv(self.soc)
        p_low, p_high = battery.power_limits(ocv)
        if self.soc <= battery.soc_min:
            p_high = min(p_high, self._aux)      # the motor may not discharge; aux stays supplied
        if self.soc >= battery.soc_max:
            p_low = max(p_low, 0.0)              # no charging above the upper SoC limit
        if motor_torque == 0.0:
            # a zero torque command idles the inverter: no draw, the spin loss drags the shaft
            motor_torque, p_motor = -self.motor.spin_drag_torque(motor_speed), 0.0
        else:
            p_motor = self.motor.electric_power(motor_speed, motor_torque)
        p_battery = p_motor + self._aux
        if p_battery > p_high or p_battery < p_low:
            flags |= FAULT_BATTERY_LIMIT
            allowed = (p_high if p_battery > p_high else p_low) - self._aux
            if p_battery > p_high and self.motor.electric_power(motor_speed, 0.0) > allowed:
                # even zero torque draws more than the battery may give (at soc_min): the
                # inverter idles, and the spin loss is a drag on the driveline, not a draw
                motor_torque, p_motor = -self.motor.spin_drag_torque(motor_speed), 0.0
            else:
                motor_torque = self._torque_for_power(motor_speed, motor_torque, allowed)
                p_motor = self.motor.electric_power(motor_speed, motor_torque)
            p_battery = p_motor + self._aux
        current = battery.current(ocv, p_battery)
        if current is None:     # only at the cells' maximum-power point; cap there
            current = min(battery.current_max, ocv / (2.0 * battery.resistance))
        current = min(max(current, battery.current_min), battery.current_max)
        p_battery = battery.power(ocv, current)
        return motor_torque, p_motor, current, p_battery, ocv, flags

    def _wheels_phase(self, engine, motor_torque):
        """Eq. 2 with the sign-dependent final-drive efficiency; friction brakes add what a
        braking demand needs beyond the powertrain; a positive shortfall is flagged.
        Returns (shaft torque, powertrain torque at the wheels, brake torque, wheel torque, faults)."""
        flags = 0
        _, engine_torque, _, clutch_closed, _, ratio, eta_gb, _ = engine
        shaft_torque = motor_torque + (eta_gb * ratio * engine_torque if clutch_closed else 0.0)
        eta_f = self._eta_f if shaft_torque >= 0.0 else 1.0 / self._eta_f
        powertrain_torque = eta_f * self._rf * shaft_torque
        demand = self.demand
        brake = powertrain_torque - demand if demand < 0.0 and powertrain_torque > demand else 0.0
        if demand > 0.0 and powertrain_torque < demand - self.config.shortfall_tolerance_nm:
            flags |= FAULT_SPEED_SHORTFALL
            self.shortfall_steps += 1
        return shaft_torque, powertrain_torque, brake, powertrain_torque - brake, flags

    def _longitudinal_phase(self, wheel_torque, v0):
        """m_e dv/dt = F_wheel - F_aero - F_roll - F_grade; the car does not roll backwards
        (brakes hold it). Returns (acceleration, v1, v_mid, rolling force used, climbing force)."""
        dt = self.config.dt
        grade = self.grade
        force = wheel_torque / self._rw
        aero = self._drag * v0 * v0
        rolling = self._m * GRAVITY * self._fr * math.cos(grade)
        climbing = self._m * GRAVITY * math.sin(grade)
        resisting = aero + climbing + (rolling if v0 > 0.0 else 0.0)
        if v0 <= 0.0 and force <= resisting + rolling:
            acceleration, v1 = 0.0, 0.0
            rolling_used = 0.0
        else:
            acceleration = (force - resisting) / self._me
            v1 = v0 + acceleration * dt
            rolling_used = rolling
            if v1 < 0.0:
                v1, acceleration = 0.0, -v0 / dt
        v_mid = 0.5 * (v0 + v1)
        self.position += v_mid * dt
        return acceleration, v1, v_mid, rolling_used, climbing

    def _book_ledger(self, engine, electric, wheels, motion, v0, wheel_speed, motor_speed):
        """The energy ledger (drivetrain powers at the step's start speed, road loads at mid
        speed; the force mismatch between the two lands in the ledger's residual)."""
        dt = self.config.dt
        engine_speed, engine_torque, fuel_rate, clutch_closed, gear_engine_speed, _, eta_gb, _ = engine
        motor_torque, p_motor, current, _, ocv, _ = electric
        shaft_torque, powertrain_torque, brake, _, _ = wheels
        _, v1, v_mid, rolling_used, climbing = motion
        battery = self.battery
        led = self.ledger
        led.fuel_chemical += fuel_rate * FUEL_LHV_J_PER_KG * dt
        led.engine_loss += (fuel_rate * FUEL_LHV_J_PER_KG - engine_torque * engine_speed) * dt
        led.battery_chemical += battery.cells * ocv * current * dt
        led.battery_resistive_loss += battery.cells * battery.resistance * current * current * dt
        led.aux_and_converter += self._aux * dt
        led.motor_loss += (p_motor - motor_torque * motor_speed) * dt
        if clutch_closed:
            led.clutch_loss += engine_torque * (engine_speed - gear_engine_speed) * dt
            led.gearbox_loss += (1.0 - eta_gb) * engine_torque * gear_engine_speed * dt
        shaft_power = shaft_torque * motor_speed
        led.final_drive_loss += (shaft_power - powertrain_torque * wheel_speed) * dt
        led.brake_dissipation += brake * wheel_speed * dt
        led.aero_loss += self._drag * v0 * v0 * v_mid * dt
        led.rolling_loss += rolling_used * v_mid * dt
        led.climbing_work += climbing * v_mid * dt if (v0 > 0.0 or v1 > 0.0) else 0.0
        led.kinetic_change += 0.5 * self._me * (v1 * v1 - v0 * v0)

    def _advance(self, engine, electric, wheels, motion, v0, flags):
        """Battery state and trip figures, then step k+1: driver integral, gear, demand."""
        c, dt = self.config, self.config.dt
        battery = self.battery
        fuel_rate = engine[2]
        motor_torque, _, current, p_battery, ocv, _ = electric
        brake = wheels[2]
        acceleration, v1 = motion[0], motion[1]
        self.soc -= current * dt / battery.capacity_c
        self.ah_throughput += abs(current) * dt / 3600.0
        self.electric_energy += p_battery * dt
        self.fuel_used += fuel_rate * dt
        error = self.reference.speed[min(self.k, self.steps - 1)] - v0
        self.squared_speed_error += error * error
        if flags:
            self.fault_steps += 1
            self.fault_count += bin(flags).count('1')
        self.fault_flags = flags
        self.last = dict(current=current, voltage=battery.cells * ocv - battery.cells * battery.resistance * current,
                         power=p_battery, motor_torque=motor_torque, brake=brake, fuel_rate=fuel_rate,
                         acceleration=acceleration)
        self.speed = v1
        self.k += 1
        k = min(self.k, self.steps - 1)
        integral = self.driver_integral + c.driver_ki * (self.reference.speed[k] - v1) * dt
        self.driver_integral = min(max(integral, -c.driver_integral_limit), c.driver_integral_limit)
        self._update_gear()
        self._update_demand()

    def _torque_for_power(self, motor_speed, torque, power):
        """Motor torque between 0 and ``torque`` whose electric power is ``power`` (bisection)."""
        low, high = 0.0, torque
        p_zero = self.motor.electric_power(motor_speed, 0.0)
        if (p_zero - power) * (self.motor.electric_power(motor_speed, torque) - power) > 0.0:
            return 0.0 if abs(p_zero - power) < abs(self.motor.electric_power(motor_speed, torque) - power) else torque
        for _ in range(30):
            mid = 0.5 * (low + high)
            if (self.motor.electric_power(motor_speed, mid) - power) * (p_zero - power) > 0.0:
                low = mid
            else:
                high = mid
        # the end of the bracket that keeps the battery inside its limit
        return high

    def result(self, trace=None):
        steps = max(self.k, 1)
        dt = self.config.dt
        duration = self.k * dt
        return TripResult(
            duration_s=duration, distance_m=self.position, fuel_kg=self.fuel_used,
            ah_throughput=self.ah_throughput,
            mean_c_rate=(self.ah_throughput / self._capacity_ah) / (duration / 3600.0) if duration > 0 else 0.0,
            final_soc=self.soc, engine_starts=self.engine_starts,
            speed_rms_error_mps=math.sqrt(self.squared_speed_error / steps),
            shortfall_steps=self.shortfall_steps, fault_steps=self.fault_steps, fault_count=self.fault_count,
            energy=self.ledger, electric_energy_j=self.electric_energy,
            cost_eur=energy_cost_eur(self.fuel_used, self.electric_energy), trace=trace or {})


TRACE_FIELDS = ('time_s', 'position_m', 'speed_mps', 'speed_reference_mps', 'soc', 'battery_current_a',
                'engine_on', 'gear', 'engine_torque_nm', 'motor_torque_nm', 'brake_torque_nm',
                'wheel_torque_demand_nm', 'fuel_rate_kgps', 'fault_flags')


def simulate(vehicle, trip, controller, config=PlantConfig(), trace_every=0):
    """Run a whole trip with ``controller(snapshot) -> Command`` (no ROS involved).

    ``trace_every`` > 0 records every n-th state's TRACE_FIELDS into the result's trace.
    """
    plant = Plant(vehicle, trip, config)
    trace = {name: [] for name in TRACE_FIELDS} if trace_every else None
    while True:
        state = plant.observe()
        if trace is not None and state.step % trace_every == 0:
            for name in TRACE_FIELDS:
                trace[name].append(getattr(state, name))
        if state.trip_finished:
            break
        plant.step(controller(state))
    return plant.result(trace)
