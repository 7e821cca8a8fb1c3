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

The physics of a step is compiled (phev_plant_sim.plant_core, numba); ``Plant`` holds
its state array and names it, and ``simulate`` runs a whole trip in the compiled loop
when the controller has a compiled form (phev_plant_sim.loop).
"""

import math
from dataclasses import dataclass, field

import numpy as np

from phev_core.components import Battery, Engine, Motor
from phev_core.quasi_static import energy_cost_eur
from phev_core.road import GradeProfile, SpeedReference
from phev_plant_sim import plant_core as core
from phev_plant_sim.plant_core import (  # noqa: F401 (the plant's public constants)
    FAULT_BATTERY_LIMIT, FAULT_COMMAND_CLIPPED, FAULT_COMMAND_NOT_FINITE, FAULT_COMMAND_STALE, FAULT_COMMAND_TIMEOUT,
    FAULT_SPEED_SHORTFALL, FUEL_LHV_J_PER_KG, GRAVITY)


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
    latitude_deg: float
    longitude_deg: float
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
    # the fuel's chemical energy by what the engine was doing (the five sum to fuel_chemical)
    fuel_standstill: float = 0.0    # idling with the car at a stop
    fuel_charging: float = 0.0      # moving, the battery charging (the load point shifted up)
    fuel_engine_only: float = 0.0   # moving, the engine alone (the motor idle or nearly)
    fuel_assist: float = 0.0        # moving, the motor adding torque from the battery
    fuel_starts: float = 0.0        # the restarts' fuel
    engine_work: float = 0.0        # the engine's shaft work, int T w dt

    @property
    def supplied(self):
        return self.fuel_chemical + self.battery_chemical

    @property
    def engine_efficiency(self):
        """The engine's mean efficiency while it ran: its work over the fuel it burnt
        running (restarts excluded); nan if it never ran."""
        running = self.fuel_chemical - self.fuel_starts
        return self.engine_work / running if running > 0.0 else math.nan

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


def _state_property(slot, kind=float, doc=None):
    return property(lambda self: kind(self.state[slot]), doc=doc)


class Plant:
    """One trip through the plant: ``observe()`` the state at step k, ``step(command)``
    to k+1 (the compiled ``plant_core.plant_step``)."""

    def __init__(self, vehicle, trip, config=PlantConfig()):
        self.vehicle, self.trip, self.config = vehicle, trip, config
        self.engine = Engine(vehicle, vehicle.engine_idle_speed, vehicle.engine_torque_lag)
        self.motor = Motor(vehicle, vehicle.motor_max_speed)
        self.battery = Battery(vehicle)
        self.reference = SpeedReference(trip, config.dt)
        self.road = GradeProfile(trip, smoothing_m=config.grade_smoothing_m)
        self.steps = self.reference.steps
        self.data = core.plant_data(vehicle, config, self.engine, self.motor, self.battery)
        self.road_data = core.road_data(self.reference, self.road)
        self.state = np.zeros(core.S_SLOTS)
        self._capacity_ah = vehicle.capacity_ah
        self.reset()

    def reset(self):
        core.plant_reset(self.state, self.data, self.road_data)

    k = _state_property(core.S_K, int)
    position = _state_property(core.S_POSITION)
    speed = _state_property(core.S_SPEED)
    soc = _state_property(core.S_SOC)
    gear = _state_property(core.S_GEAR, int)
    engine_on = _state_property(core.S_ENGINE_ON, bool)
    engine_torque = _state_property(core.S_ENGINE_TORQUE)
    demand = _state_property(core.S_DEMAND, doc="the driver's wheel torque demand at step k")
    grade = _state_property(core.S_GRADE)
    fuel_used = _state_property(core.S_FUEL_USED)
    ah_throughput = _state_property(core.S_AH_THROUGHPUT)
    electric_energy = _state_property(core.S_ELECTRIC_ENERGY, doc='battery terminal energy out, J')
    engine_starts = _state_property(core.S_ENGINE_STARTS, int)
    fault_count = _state_property(core.S_FAULT_COUNT, int)
    fault_steps = _state_property(core.S_FAULT_STEPS, int)
    shortfall_steps = _state_property(core.S_SHORTFALL_STEPS, int)
    fault_flags = _state_property(core.S_FAULT_FLAGS, int)

    @property
    def ledger(self):
        return ledger_from_state(self.state)

    @property
    def last(self):
        """What the last step did (battery current, voltage and power, motor and brake torque, ...)."""
        s = self.state
        return dict(current=s[core.S_LAST_CURRENT], voltage=s[core.S_LAST_VOLTAGE], power=s[core.S_LAST_POWER],
                    motor_torque=s[core.S_LAST_MOTOR_TORQUE], brake=s[core.S_LAST_BRAKE],
                    fuel_rate=s[core.S_LAST_FUEL_RATE], acceleration=s[core.S_LAST_ACCELERATION])

    @property
    def finished(self):
        return self.state[core.S_K] >= self.steps - 1

    def observe(self):
        values = self.state.tolist()
        k = int(values[core.S_K])
        fields = {name: core.FIELD_KINDS.get(name, float)(values[slot]) for name, slot in core.SNAPSHOT_SLOTS.items()}
        return PlantSnapshot(step=k, time_s=k * self.config.dt, trip_finished=k >= self.steps - 1, **fields)

    def step(self, command, extra_faults=0):
        """Apply ``command`` (None: none arrived) within every limit and integrate from step
        k to k+1; returns the FAULT_* bits of the step."""
        if command is None:
            return core.plant_step(self.state, self.data, self.road_data, False, False, 0.0, 0.0, extra_faults)
        return core.plant_step(self.state, self.data, self.road_data, True, bool(command.engine_on),
                               float(command.engine_torque_nm), float(command.motor_torque_nm), extra_faults)

    def result(self, trace=None):
        return trip_result(self.state, self.config.dt, self._capacity_ah, trace)


def ledger_from_state(state):
    return EnergyLedger(*(float(state[core.S_LEDGER + i]) for i in range(len(core.LEDGER_FIELDS))))


# The key of a run bag's custom data that holds the trip's EnergyLedger (JSON, J), written
# by both engines of the comparison when the trip ends, read by the report.
LEDGER_KEY = 'phev.energy_ledger_j'


def ledger_text(ledger):
    """An EnergyLedger as the JSON text of a bag's custom data (every field, in J)."""
    import json
    from dataclasses import asdict

    return json.dumps({name: round(value, 3) for name, value in asdict(ledger).items()})


def ledger_from_text(text):
    """The EnergyLedger of ``ledger_text``; ValueError if it is not one (a missing field of
    an older writer reads as 0)."""
    import json

    values = json.loads(text)
    if not isinstance(values, dict) or not all(isinstance(values.get(name, 0.0), (int, float))
                                               for name in core.LEDGER_FIELDS):
        raise ValueError(f"not an energy ledger: {text[:80]!r}")
    return EnergyLedger(**{name: float(values.get(name, 0.0)) for name in core.LEDGER_FIELDS})


def trip_result(state, dt, capacity_ah, trace=None):
    """A whole trip's figures from a plant state array."""
    k = int(state[core.S_K])
    steps = max(k, 1)
    duration = k * dt
    ah, fuel, electric = (float(state[slot]) for slot in (core.S_AH_THROUGHPUT, core.S_FUEL_USED,
                                                          core.S_ELECTRIC_ENERGY))
    return TripResult(
        duration_s=duration, distance_m=float(state[core.S_POSITION]), fuel_kg=fuel, ah_throughput=ah,
        mean_c_rate=(ah / capacity_ah) / (duration / 3600.0) if duration > 0 else 0.0,
        final_soc=float(state[core.S_SOC]), engine_starts=int(state[core.S_ENGINE_STARTS]),
        speed_rms_error_mps=math.sqrt(state[core.S_SQUARED_SPEED_ERROR] / steps),
        shortfall_steps=int(state[core.S_SHORTFALL_STEPS]), fault_steps=int(state[core.S_FAULT_STEPS]),
        fault_count=int(state[core.S_FAULT_COUNT]), energy=ledger_from_state(state), electric_energy_j=electric,
        cost_eur=energy_cost_eur(fuel, electric), trace=trace or {})


TRACE_FIELDS = core.TRACE_FIELDS


def simulate(vehicle, trip, controller, config=PlantConfig(), trace_every=0):
    """Run a whole trip with ``controller(snapshot) -> Command`` (no ROS involved).

    A controller with ``compiled()`` (the rule controller, phev_ecms' EcmsController) runs
    in the plant's compiled loop (``plant_core.run_loop``), any other callable step by step
    from Python; both give the same results. ``trace_every`` > 0 records every n-th state's
    TRACE_FIELDS into the result's trace. A controller with ``reset()`` is reset first: the
    compiled loop carries its state along a trip.
    """
    plant = Plant(vehicle, trip, config)
    if hasattr(controller, 'reset'):
        controller.reset()
    if hasattr(controller, 'compiled'):
        rows = plant.steps // trace_every + 1 if trace_every else 0
        trace = np.zeros((rows, len(TRACE_FIELDS)))
        written = core.run_loop(*controller.compiled(), plant.state, plant.data, plant.road_data, trace,
                                core._TRACE_SLOTS, int(trace_every))
        return plant.result(_trace_dict(trace[:written]) if trace_every else None)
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


def _trace_dict(rows):
    """The trace's columns as lists of Python values of each field's kind (a column cast at
    once: the same values as converting each element, 3x faster)."""
    return {name: rows[:, column].astype(core.FIELD_KINDS.get(name, float)).tolist()
            for column, name in enumerate(TRACE_FIELDS)}


def simulate_many(vehicle, trips, controllers, config=PlantConfig(), trace_every=0, workers=None):
    """``simulate`` for many (trip, controller) pairs at once, in order, on ``workers``
    threads (default: every core). The compiled loop releases the GIL, so trips run in
    parallel in one process (no pickling, the maps loaded once); a controller without
    ``compiled()`` still runs, under the GIL. ``controllers`` and ``config`` may be one
    per trip (each controller object drives one trip: it carries that trip's state).
    """
    import os
    from concurrent.futures import ThreadPoolExecutor

    trips = list(trips)
    controllers = list(controllers)
    configs = list(config) if isinstance(config, (list, tuple)) else [config] * len(trips)
    if not len(trips) == len(controllers) == len(configs):
        raise ValueError(f"{len(trips)} trips, {len(controllers)} controllers and {len(configs)} configs: "
                         "give one controller (and one config, or a single one) per trip")
    if len({id(controller) for controller in controllers}) < len(controllers):
        raise ValueError("the same controller object is given for two trips: it would carry one trip's "
                         "state into the other; make one per trip")
    workers = workers or os.cpu_count() or 1
    with ThreadPoolExecutor(max_workers=workers) as pool:
        runs = [pool.submit(simulate, vehicle, trip, controller, run_config, trace_every)
                for trip, controller, run_config in zip(trips, controllers, configs)]
        return [run.result() for run in runs]
