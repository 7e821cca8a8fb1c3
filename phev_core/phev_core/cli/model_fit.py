"""model_fit: fit the quasi-static model (Sec. 2) to a vehicle's maps, print the errors,
and optionally draw the fits over the maps (the paper's Fig. 2)."""

import argparse
import sys

import numpy as np

from phev_core.errors import InputError
from phev_core.quasi_static import component_models, fit_quasi_static_model
from phev_core.vehicle import default_vehicle_path, load_vehicle


def build_parser():
    parser = argparse.ArgumentParser(
        prog='model_fit',
        description=('Fit the quasi-static powertrain model of the paper (Eqs. 3, 4, 8, 16) to the '
                     "vehicle's scaled component maps by linear least squares and print the fit errors."))
    parser.add_argument('--vehicle', help='vehicle YAML (default: the Table 1 vehicle of phev_core)')
    parser.add_argument('--plot', metavar='PNG', help='draw the fits over the maps into this PNG file')
    return parser


def main(argv=None):
    args = build_parser().parse_args(argv)
    try:
        vehicle = load_vehicle(args.vehicle or default_vehicle_path())
    except InputError as error:
        print(f"model_fit: error: {error}", file=sys.stderr)
        return 2
    model = fit_quasi_static_model(vehicle)
    r = model.report
    print(f"vehicle {vehicle.name} ({vehicle.source})")
    print(f"  engine fuel rate, affine per speed (Eq. 4):   rms {r.fuel_rms_kgps * 1e3:.4f} g/s "
          f"({r.fuel_rms_relative * 100:.1f} % of the mean), max {r.fuel_max_kgps * 1e3:.4f} g/s")
    print(f"  motor power, quadratic per speed (Eq. 3):     rms {r.motor_rms_w:.0f} W, max {r.motor_max_w:.0f} W")
    print(f"  cell OCV, affine in SoC {vehicle.soc_min:.2f}-{vehicle.soc_max:.2f} (Eq. 8): a0 = {model.a0:.4f} V, "
          f"a1 = {model.a1:.4f} V; rms {r.ocv_rms_v * 1e3:.1f} mV, max {r.ocv_max_v * 1e3:.1f} mV")
    print(f"  SoC rate, quadratic per speed (Eq. 16):       rms {r.soc_rate_rms * 3600:.4f} /h, "
          f"max {r.soc_rate_max * 3600:.4f} /h")
    if args.plot:
        plot_fits(vehicle, model, args.plot)
        print(f"  figure: {args.plot}")
    return 0


def plot_fits(vehicle, model, path):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    engine, motor, battery = component_models(vehicle)
    fig, axes = plt.subplots(2, 2, figsize=(11, 8))
    ax = axes[0, 0]
    fuel = vehicle.engine_fuel_rate
    for index in range(0, len(fuel.speed), 2):
        speed = fuel.speed[index]
        inside = fuel.torque <= engine.max_torque(speed) + 1e-9
        line, = ax.plot(fuel.torque[inside], fuel.values[index, inside] * 1e3, 'o', ms=4)
        torque = np.linspace(0, engine.max_torque(speed), 20)
        ax.plot(torque, model.fuel_rate(speed, torque) * 1e3, '-', color=line.get_color(),
                label=f'{speed:.0f} rad/s')
    ax.set(xlabel='engine torque [N m]', ylabel='fuel rate [g/s]', title='engine: map (o) and affine fit (Eq. 4)')
    ax.legend(fontsize=7)
    ax = axes[0, 1]
    for speed in (50.0, 150.0, 300.0, 500.0):
        torque = np.linspace(motor.min_torque(speed), motor.max_torque(speed), 41)
        line, = ax.plot(torque, motor.electric_power_many(speed, torque) / 1e3, 'o', ms=3)
        ax.plot(torque, model.motor_power(speed, torque) / 1e3, '-', color=line.get_color(), label=f'{speed:.0f} rad/s')
    ax.set(xlabel='motor torque [N m]', ylabel='electric power [kW]', title='motor: map (o) and quadratic fit (Eq. 3)')
    ax.legend(fontsize=7)
    ax = axes[1, 0]
    soc = battery.ocv_curve.x_array
    ax.plot(soc, battery.ocv_curve.y_array, 'o', ms=3, label='cell OCV (LG M50, Chen2020)')
    ax.plot(soc, model.open_circuit_voltage(soc), '-', label='affine fit over the SoC window')
    ax.axvspan(vehicle.soc_min, vehicle.soc_max, alpha=0.1)
    ax.set(xlabel='SoC', ylabel='cell voltage [V]', title='battery (Eq. 8)')
    ax.legend(fontsize=7)
    ax = axes[1, 1]
    for speed in (50.0, 150.0, 300.0, 500.0):
        torque = np.linspace(motor.min_torque(speed), motor.max_torque(speed), 41)
        soc_mid = 0.5 * (vehicle.soc_min + vehicle.soc_max)
        exact = model.soc_rate(model.battery_power(model.motor_power(speed, torque)), soc_mid)
        line, = ax.plot(torque, exact * 3600, 'o', ms=3)
        ax.plot(torque, model.simplified_soc_rate(speed, torque) * 3600, '-', color=line.get_color(),
                label=f'{speed:.0f} rad/s')
    ax.set(xlabel='motor torque [N m]', ylabel='SoC rate [1/h]',
           title='simplified model: simple model (o), quadratic (Eq. 16)')
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == '__main__':
    sys.exit(main())
