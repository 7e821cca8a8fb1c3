"""Vehicle description (paper Sec. 2, Table 1): one YAML file per vehicle.

Every dimensional quantity is written "value unit" and converted to SI on loading, so
a wrong unit is caught rather than silently misread. The component maps are measured
maps (ADVISOR, PyBaMM; see maps/README.md) scaled to the ratings in the file:

- engine: torque by k_T = rated max torque / map max torque, speed by k_w = speed of
  rated max power / speed of the map's max power; fuel rate by k_T * k_w, so the
  specific consumption (BSFC) at corresponding operating points is kept;
- motor: torque by k_T = rated max torque / map max torque, speed by k_w = rated base
  speed / the map's base speed (the last speed of full torque), efficiency at
  corresponding points unchanged (losses scale by k_T k_w, as power does);
- battery: the cell OCV curve against SoC carries over unchanged.

Every error names the file, the key path (e.g. ``battery.cell_resistance``) and the value.
"""

import csv
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from phev_core.errors import InputError, load_yaml_mapping

MAPS_DIR = Path(__file__).resolve().parent / 'maps'

# unit written -> (SI unit, factor to SI)
_UNITS = {
    'kg': ('kg', 1.0), 'm': ('m', 1.0), 'm^2': ('m^2', 1.0), 'kg m^2': ('kg m^2', 1.0),
    'kg/m^3': ('kg/m^3', 1.0), 'W': ('W', 1.0), 'kW': ('W', 1e3), 'Ah': ('C', 3600.0),
    'Ohm': ('Ohm', 1.0), 'mOhm': ('Ohm', 1e-3), 'V': ('V', 1.0), 'A': ('A', 1.0),
    'Nm': ('N m', 1.0), 'N m': ('N m', 1.0), 'rad/s': ('rad/s', 1.0), 'rpm': ('rad/s', np.pi / 30),
    's': ('s', 1.0), 'ms': ('s', 1e-3),
}


@dataclass(frozen=True)
class Map2D:
    """z(speed, torque) on a rectangular grid (speed rows, torque columns)."""

    speed: np.ndarray
    torque: np.ndarray
    values: np.ndarray


@dataclass(frozen=True)
class Curve:
    x: np.ndarray
    y: np.ndarray


@dataclass(frozen=True)
class Vehicle:
    name: str
    source: str
    # chassis
    mass: float
    frontal_area: float
    drag_coefficient: float
    rolling_resistance: float
    wheel_radius: float
    wheel_inertia: float
    air_density: float
    # driveline
    final_drive_ratio: float
    final_drive_efficiency: float
    gear_ratios: tuple
    gear_efficiencies: tuple
    # electrical
    aux_power: float
    converter_efficiency: float
    # battery (per cell; cells in series)
    cells_in_series: int
    cell_capacity_c: float
    cell_resistance: float
    cell_nominal_voltage: float
    cell_current_min: float
    cell_current_max: float
    soc_min: float
    soc_max: float
    ocv: Curve                      # cell OCV [V] against SoC
    # engine, scaled to the ratings
    engine_max_power: float
    engine_fuel_rate: Map2D         # kg/s over (rad/s, N m)
    engine_max_torque: Curve        # N m over rad/s
    engine_idle_speed: float        # rad/s
    engine_torque_lag: float        # s, first-order time constant of the torque response
    engine_restart_idle_s: float    # s, a warm restart costs the fuel of this long idling
    # motor, scaled to the ratings
    motor_max_power: float
    motor_efficiency: Map2D         # motoring efficiency over (rad/s, N m)
    motor_max_torque: Curve         # N m over rad/s (motoring)
    motor_min_torque: Curve         # N m over rad/s (generating, negative)
    motor_max_speed: float          # rad/s; constant power beyond the map's last row

    @property
    def equivalent_mass(self):
        """m_e of Eq. 1: vehicle mass plus the wheels' rotating inertia at the wheel radius."""
        return self.mass + self.wheel_inertia / self.wheel_radius ** 2

    @property
    def pack_energy_wh(self):
        return self.cells_in_series * self.cell_nominal_voltage * self.cell_capacity_c / 3600.0

    @property
    def gear_count(self):
        return len(self.gear_ratios)

    @property
    def capacity_ah(self):
        return self.cell_capacity_c / 3600.0

    def auxiliary_battery_power(self, aux_power=None):
        """Eq. 9: the battery power an auxiliary load (default: the vehicle's own) draws
        through the DC/DC converter, P_aux (2 - eta_pc)."""
        return (self.aux_power if aux_power is None else aux_power) * (2.0 - self.converter_efficiency)


class _Reader:
    """Reads typed values out of the nested YAML mapping, naming key paths in errors."""

    def __init__(self, path, data):
        self.path, self.data = path, data

    def raw(self, key):
        node = self.data
        for part in key.split('.'):
            if not isinstance(node, dict) or part not in node:
                raise InputError(self.path, key, None, "required key missing")
            node = node[part]
        return node

    def number(self, key, low=None, high=None, open_low=False):
        value = self.raw(key)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
            raise InputError(self.path, key, value, "expected a plain number (no unit)")
        self._check(key, value, float(value), low, high, open_low, '')
        return float(value)

    def quantity(self, key, si_unit, low=None, high=None, open_low=False):
        value = self.raw(key)
        match = re.fullmatch(r'\s*([-+]?[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s+(.+?)\s*', str(value))
        if not match or match.group(2) not in _UNITS:
            raise InputError(self.path, key, value,
                             f"expected 'value unit' with a unit of {si_unit} "
                             f"(one of {sorted(u for u, (s, _) in _UNITS.items() if s == si_unit)})")
        unit_si, factor = _UNITS[match.group(2)]
        if unit_si != si_unit:
            raise InputError(self.path, key, value, f"wrong unit: {match.group(2)} is not a unit of {si_unit}")
        si = float(match.group(1)) * factor
        self._check(key, value, si, low, high, open_low, si_unit)
        return si

    def _check(self, key, value, si, low, high, open_low, unit):
        if low is not None and (si <= low if open_low else si < low):
            raise InputError(self.path, key, value,
                             f"must be {'above' if open_low else 'at least'} {low:g} {unit}".rstrip())
        if high is not None and si > high:
            raise InputError(self.path, key, value, f"must be at most {high:g} {unit}".rstrip())

    def numbers(self, key, count, low, high):
        values = self.raw(key)
        if not isinstance(values, list) or len(values) != count:
            raise InputError(self.path, key, values, f"expected a list of {count} numbers")
        for index, value in enumerate(values):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not low < value <= high:
                raise InputError(self.path, f"{key}[{index}]", value, f"expected a number in ({low:g}, {high:g}]")
        return tuple(float(v) for v in values)

    def map_file(self, key, maps_dir):
        """The map a vehicle file names: a relative path inside the vehicle file's folder, or
        else inside the package maps. A name that leads out of both (absolute, or climbing
        out with ..) is refused without opening the file, so no error quotes foreign content."""
        name = self.raw(key)
        if not isinstance(name, str) or not name.strip():
            raise InputError(self.path, key, name, "expected the name of a map file (e.g. engine_fuel_map.csv)")
        folders = (self.path.resolve().parent, Path(maps_dir).resolve())
        inside = False
        for folder in folders:
            candidate = (folder / name).resolve()
            if candidate.is_relative_to(folder):
                inside = True
                if candidate.is_file():
                    return candidate
        if not inside:
            raise InputError(self.path, key, name, f"leads outside the vehicle file's folder ({folders[0]}) and the "
                                                   f"package maps ({folders[1]}): maps are read from those only")
        raise InputError(self.path, key, name, f"map file not found in {folders[0]} or {folders[1]}")


def _csv_rows(path, key_path, source, columns=None):
    """Header and numeric table of a map CSV; a hole in a used column is an error."""
    rows = list(csv.reader(line for line in path.read_text().splitlines() if line and not line.startswith('#')))
    header, body = rows[0], rows[1:]
    used = range(len(header)) if columns is None else [header.index(c) for c in columns if c in header]
    table = np.full((len(body), len(header)), np.nan)
    for i, row in enumerate(body):
        for j in used:
            cell = row[j].strip() if j < len(row) else ''
            try:
                table[i, j] = float(cell)
            except ValueError:
                raise InputError(source, key_path, cell,
                                 f"hole or non-number in {path.name}, data row {i + 1}, column '{header[j]}'") from None
    return header, table


def load_map2d(path, key_path, source):
    header, table = _csv_rows(path, key_path, source)
    try:
        torque = np.array([float(h) for h in header[1:]])
    except ValueError:
        raise InputError(source, key_path, header, f"torque grid of {path.name} is not numeric") from None
    speed, values = table[:, 0], table[:, 1:]
    for axis, name in ((speed, 'speed'), (torque, 'torque')):
        if np.any(np.diff(axis) <= 0):
            raise InputError(source, key_path, axis.tolist(), f"{name} grid of {path.name} is not increasing")
    return Map2D(speed, torque, values)


def load_curve(path, key_path, source, x_column, y_column):
    header, table = _csv_rows(path, key_path, source, columns=(x_column, y_column))
    for column in (x_column, y_column):
        if column not in header:
            raise InputError(source, key_path, header, f"{path.name} has no column '{column}'")
    x, y = table[:, header.index(x_column)], table[:, header.index(y_column)]
    if np.any(np.diff(x) <= 0):
        raise InputError(source, key_path, x.tolist(), f"'{x_column}' of {path.name} is not increasing")
    return Curve(x, y)


def load_vehicle(path, maps_dir=MAPS_DIR):
    """Load, check, convert to SI and scale the maps of one vehicle YAML file."""
    path = Path(path)
    data = load_yaml_mapping(path, 'vehicle sections')
    r = _Reader(path, data)
    gears = r.numbers('driveline.gear_ratios', len(r.raw('driveline.gear_ratios') or [1]), 0.0, 10.0)
    cells = r.number('battery.cells_in_series', 1, 1000)
    if cells != int(cells):
        raise InputError(path, 'battery.cells_in_series', r.raw('battery.cells_in_series'), "expected a whole number")

    engine_torque = r.quantity('engine.max_torque', 'N m', 0.0, 2000.0, open_low=True)
    engine_power = r.quantity('engine.max_power', 'W', 0.0, 1e6, open_low=True)
    engine_power_speed = r.quantity('engine.max_power_speed', 'rad/s', 0.0, 2000.0, open_low=True)
    fuel_map = load_map2d(r.map_file('engine.fuel_map', maps_dir), 'engine.fuel_map', path)
    engine_curve = load_curve(r.map_file('engine.max_torque_map', maps_dir), 'engine.max_torque_map', path,
                              'speed_rad_s', 'max_torque_Nm')
    map_power = engine_curve.x * engine_curve.y
    k_torque = engine_torque / engine_curve.y.max()
    k_speed = engine_power_speed / engine_curve.x[np.argmax(map_power)]

    motor_torque = r.quantity('motor.max_torque', 'N m', 0.0, 5000.0, open_low=True)
    efficiency_map = load_map2d(r.map_file('motor.efficiency_map', maps_dir), 'motor.efficiency_map', path)
    if np.any((efficiency_map.values <= 0) | (efficiency_map.values > 1)):
        raise InputError(path, 'motor.efficiency_map', float(efficiency_map.values.max()),
                         "efficiencies must lie in (0, 1]")
    motor_file = r.map_file('motor.max_torque_map', maps_dir)
    motor_curve = load_curve(motor_file, 'motor.max_torque_map', path, 'speed_rad_s', 'max_torque_Nm')
    motor_gen = load_curve(motor_file, 'motor.max_torque_map', path, 'speed_rad_s', 'max_gen_torque_Nm')
    k_motor = motor_torque / motor_curve.y.max()
    motor_base_speed = r.quantity('motor.base_speed', 'rad/s', 0.0, 2000.0, open_low=True)
    flat_end = np.flatnonzero(motor_curve.y >= motor_curve.y.max() * (1 - 1e-3))[-1]
    k_motor_speed = motor_base_speed / motor_curve.x[flat_end]

    ocv = load_curve(r.map_file('battery.ocv_map', maps_dir), 'battery.ocv_map', path, 'soc', 'ocv_V')
    soc_min = r.number('battery.soc_min', 0.0, 1.0)
    soc_max = r.number('battery.soc_max', 0.0, 1.0)
    if soc_min >= soc_max:
        raise InputError(path, 'battery.soc_min', soc_min, f"must be below battery.soc_max ({soc_max})")
    current_min = r.quantity('battery.cell_current_min', 'A', -1e4, 0.0)
    current_max = r.quantity('battery.cell_current_max', 'A', 0.0, 1e4, open_low=True)

    return Vehicle(
        name=str(data.get('name', path.stem)), source=str(path),
        mass=r.quantity('chassis.mass', 'kg', 0.0, 1e5, open_low=True),
        frontal_area=r.quantity('chassis.frontal_area', 'm^2', 0.0, 20.0, open_low=True),
        drag_coefficient=r.number('chassis.drag_coefficient', 0.0, 2.0, open_low=True),
        rolling_resistance=r.number('chassis.rolling_resistance', 0.0, 0.1),
        wheel_radius=r.quantity('chassis.wheel_radius', 'm', 0.0, 2.0, open_low=True),
        wheel_inertia=r.quantity('chassis.wheel_inertia', 'kg m^2', 0.0, 1e3),
        air_density=r.quantity('chassis.air_density', 'kg/m^3', 0.0, 2.0, open_low=True),
        final_drive_ratio=r.number('driveline.final_drive_ratio', 0.0, 20.0, open_low=True),
        final_drive_efficiency=r.number('driveline.final_drive_efficiency', 0.0, 1.0, open_low=True),
        gear_ratios=gears,
        gear_efficiencies=r.numbers('driveline.gear_efficiencies', len(gears), 0.0, 1.0),
        aux_power=r.quantity('electrical.aux_power', 'W', 0.0, 1e5),
        converter_efficiency=r.number('electrical.converter_efficiency', 0.0, 1.0, open_low=True),
        cells_in_series=int(cells),
        cell_capacity_c=r.quantity('battery.cell_capacity', 'C', 0.0, 1e7, open_low=True),
        cell_resistance=r.quantity('battery.cell_resistance', 'Ohm', 0.0, 1.0, open_low=True),
        cell_nominal_voltage=r.quantity('battery.cell_nominal_voltage', 'V', 0.0, 10.0, open_low=True),
        cell_current_min=current_min, cell_current_max=current_max,
        soc_min=soc_min, soc_max=soc_max, ocv=ocv,
        engine_max_power=engine_power,
        engine_fuel_rate=Map2D(fuel_map.speed * k_speed, fuel_map.torque * k_torque,
                               fuel_map.values * k_speed * k_torque * 1e-3),  # g/s -> kg/s
        engine_max_torque=Curve(engine_curve.x * k_speed, engine_curve.y * k_torque),
        engine_idle_speed=r.quantity('engine.idle_speed', 'rad/s', engine_curve.x[0] * k_speed, engine_power_speed),
        engine_torque_lag=r.quantity('engine.torque_time_constant', 's', 0.0, 5.0),
        engine_restart_idle_s=r.quantity('engine.restart_fuel_idle_time', 's', 0.0, 120.0),
        motor_max_power=r.quantity('motor.max_power', 'W', 0.0, 1e6, open_low=True),
        motor_efficiency=Map2D(efficiency_map.speed * k_motor_speed, efficiency_map.torque * k_motor,
                               efficiency_map.values),
        motor_max_torque=Curve(motor_curve.x * k_motor_speed, motor_curve.y * k_motor),
        motor_min_torque=Curve(motor_gen.x * k_motor_speed, motor_gen.y * k_motor),
        motor_max_speed=r.quantity('motor.max_speed', 'rad/s',
                                   float(motor_curve.x[motor_curve.y > 0][-1] * k_motor_speed), 5000.0),
    )


def default_vehicle_path():
    """The Table 1 vehicle shipped with phev_core (installed under share/phev_core/config)."""
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory('phev_core')) / 'config' / 'vehicle_table1.yaml'
