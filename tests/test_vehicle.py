"""Vehicle description (phev_core.vehicle): Table 1 ratings, scaled maps, checked fields."""

import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from phev_core.errors import InputError
from phev_core.vehicle import MAPS_DIR, default_vehicle_path, load_vehicle


def test_table1_vehicle_and_scaled_maps():
    v = load_vehicle(default_vehicle_path())
    assert v.mass == 1720.0 and v.cells_in_series == 60 and v.cell_resistance == pytest.approx(2.1e-3)
    assert v.pack_energy_wh == pytest.approx(60 * 3.6 * 37)          # 8 kWh
    assert v.gear_efficiencies == pytest.approx([0.88 + 0.02 * i for i in range(1, 6)])
    power = v.engine_max_torque.x * v.engine_max_torque.y
    assert power.max() == pytest.approx(65e3, rel=0.01)               # 65 kW ...
    assert v.engine_max_torque.x[np.argmax(power)] == pytest.approx(520.0)  # ... at 520 rad/s
    assert v.engine_max_torque.y.max() == pytest.approx(137.0)
    assert v.motor_max_torque.y.max() == pytest.approx(458.0)
    # fuel rate scales with k_T * k_w: same BSFC at corresponding points
    lines = [line for line in (MAPS_DIR / 'engine_FC_SI95_fuel_map_gps.csv').read_text().splitlines()
             if line and not line.startswith('#')]
    original = np.array([[float(cell) for cell in line.split(',')] for line in lines[1:]])
    k = (137.0 / 165.36) * (520.0 / 628.3185)
    assert v.engine_fuel_rate.values[0, 0] == pytest.approx(original[0, 1] * 1e-3 * k, rel=1e-3)


def write_vehicle(tmp_path, change):
    data = yaml.safe_load(default_vehicle_path().read_text())
    change(data)
    path = tmp_path / 'vehicle.yaml'
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize('change, key, value, words', [
    (lambda d: d['chassis'].update(mass='1720 lb'), 'chassis.mass', '1720 lb', "expected 'value unit'"),
    (lambda d: d['chassis'].update(mass='1720 V'), 'chassis.mass', '1720 V', 'wrong unit: V is not a unit of kg'),
    (lambda d: d['chassis'].update(mass='-5 kg'), 'chassis.mass', '-5 kg', 'must be above 0 kg'),
    (lambda d: d['battery'].pop('cell_resistance'), 'battery.cell_resistance', None, 'required key missing'),
    (lambda d: d['battery'].update(soc_min=0.95), 'battery.soc_min', 0.95, 'must be below battery.soc_max'),
    (lambda d: d['driveline'].update(gear_efficiencies=[0.9, 0.92]), 'driveline.gear_efficiencies',
     [0.9, 0.92], 'expected a list of 5 numbers'),
    (lambda d: d['engine'].update(fuel_map='nothing.csv'), 'engine.fuel_map', 'nothing.csv', 'map file not found'),
])
def test_bad_vehicle_field_names_key_path_and_value(tmp_path, change, key, value, words):
    path = write_vehicle(tmp_path, change)
    with pytest.raises(InputError) as caught:
        load_vehicle(path)
    assert (caught.value.source, caught.value.field, caught.value.value) == (str(path), key, value)
    assert words in str(caught.value)


def test_map_with_a_hole(tmp_path):
    maps = tmp_path / 'maps'
    shutil.copytree(MAPS_DIR, maps)
    fuel = maps / 'engine_FC_SI95_fuel_map_gps.csv'
    lines = fuel.read_text().splitlines()
    data_rows = [i for i, line in enumerate(lines) if line and not line.startswith('#')]
    cells = lines[data_rows[3]].split(',')
    cells[4] = ''
    lines[data_rows[3]] = ','.join(cells)
    fuel.write_text('\n'.join(lines) + '\n')
    with pytest.raises(InputError) as caught:
        load_vehicle(default_vehicle_path(), maps_dir=maps)
    assert caught.value.field == 'engine.fuel_map' and caught.value.value == ''
    assert 'hole or non-number in engine_FC_SI95_fuel_map_gps.csv, data row 3' in str(caught.value)


@pytest.mark.parametrize('name',
                         ['../../../../../../../../etc/passwd', '/etc/passwd', 'maps/../../../../../../etc/hosts'])
def test_a_map_path_that_climbs_out_of_its_folders_is_refused_unread(tmp_path, name):
    import subprocess

    from ament_index_python.packages import get_package_prefix

    path = write_vehicle(tmp_path, lambda d: d['engine'].update(fuel_map=name))
    with pytest.raises(InputError) as caught:
        load_vehicle(path)
    assert caught.value.field == 'engine.fuel_map' and 'leads outside the vehicle file' in str(caught.value)
    executable = Path(get_package_prefix('phev_core')) / 'lib' / 'phev_core' / 'model_fit'
    result = subprocess.run([str(executable), '--vehicle', str(path)], capture_output=True, text=True, timeout=120)
    assert result.returncode != 0 and 'Traceback' not in result.stderr
    assert 'engine.fuel_map' in result.stderr and 'leads outside' in result.stderr
    foreign = Path('/etc/passwd').read_text().splitlines()[0] if Path('/etc/passwd').is_file() else 'root:'
    assert foreign not in result.stderr and foreign not in result.stdout


def test_a_map_beside_the_vehicle_file_is_found_there(tmp_path):
    """A user's own map next to the vehicle file: read from there (its fuel rates, doubled
    in the copy, come out doubled)."""
    lines = (MAPS_DIR / 'engine_FC_SI95_fuel_map_gps.csv').read_text().splitlines()
    data = [i for i, line in enumerate(lines) if line and not line.startswith('#')]
    for i in data[1:]:
        cells = lines[i].split(',')
        lines[i] = ','.join([cells[0]] + [repr(2.0 * float(cell)) for cell in cells[1:]])
    (tmp_path / 'my_engine_fuel.csv').write_text('\n'.join(lines) + '\n')
    path = write_vehicle(tmp_path, lambda d: d['engine'].update(fuel_map='my_engine_fuel.csv'))
    mine, shipped = load_vehicle(path).engine_fuel_rate, load_vehicle(default_vehicle_path()).engine_fuel_rate
    assert np.allclose(mine.values, 2.0 * shipped.values, rtol=1e-12)
