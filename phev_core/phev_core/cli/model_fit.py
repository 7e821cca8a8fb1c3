"""model_fit: fit the quasi-static model (Sec. 2) to a vehicle's maps, print the errors,
and optionally draw the fits over the maps (the paper's Fig. 2)."""

import argparse
import sys

import numpy as np

from phev_core.errors import InputError
from phev_core.components import MOTOR_LOSS_TERMS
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
    engine, motor, _ = component_models(vehicle)
    r = model.report
    print(f"vehicle {vehicle.name} ({vehicle.source})")
    print(f"  engine fuel rate, convex piecewise affine per speed (Eq. 4 as a max of affine pieces): "
          f"rms {r.fuel_rms_kgps * 1e3:.4f} g/s ({r.fuel_rms_relative * 100:.1f} % of the mean), "
          f"max {r.fuel_max_kgps * 1e3:.4f} g/s")
    print("    speed rad/s  pieces  max error where the map is convex   envelope below the map where it is not")
    for row in r.fuel_rows:
        concave = ', '.join(f"{gap * 100:+.1f} % at {torque:.0f} N m" for torque, gap in row.concave_points
                            if gap < -0.03) or 'none beyond 3 %'
        print(f"    {row.speed:11.1f}  {row.pieces:6d}  {row.max_relative_error * 100:33.2f} %   {concave}")
    print(f"  engine restart: {engine.start_fuel_kg * 1e3:.2f} g ({vehicle.engine_restart_idle_s:.0f} s of idling at "
          f"{engine.fuel_rate(engine.idle_speed, 0.0) * 1e3:.3f} g/s)")
    k = dict(zip(MOTOR_LOSS_TERMS, motor.loss_model.coefficients))
    print(f"  motor loss model (fitted to {int(motor.measured.sum())} measured points, rms "
          f"{motor.fit_relative_rms * 100:.0f} %): "
          + ', '.join(f"{name} {value:.4g}" for name, value in k.items()))
    print(f"    spin loss with the inverter idle: {motor.loss_model.spin_loss(400.0):.0f} W at 400 rad/s, "
          f"{motor.loss_model.spin_loss(200.0):.0f} W at 200 rad/s")
    peak, light = motor_efficiency_figures(vehicle, motor)
    print(f"    peak motoring efficiency {peak:.3f}; at 10-25 % of rated torque, 2000-6000 rpm: min {light:.3f}")
    print(f"  motor power per speed, d0 T^2 + d1 T + d3 |T| + d2 (Eq. 3 with the inverter's conduction term): "
          f"rms {r.motor_rms_w:.0f} W, max {r.motor_max_w:.0f} W; d3 {model.d3.min():.1f}-{model.d3.max():.1f} W/N m, "
          f"power at 0 N m and 0 rad/s {float(model.motor_power(0.0, 0.0)):.0f} W")
    print(f"  cell OCV, affine in SoC {vehicle.soc_min:.2f}-{vehicle.soc_max:.2f} (Eq. 8): a0 = {model.a0:.4f} V, "
          f"a1 = {model.a1:.4f} V; rms {r.ocv_rms_v * 1e3:.1f} mV, max {r.ocv_max_v * 1e3:.1f} mV")
    print(f"  SoC rate per speed, b0 T^2 + b1 T + b3 |T| + b2 (Eq. 16): rms {r.soc_rate_rms * 3600:.4f} /h, "
          f"max {r.soc_rate_max * 3600:.4f} /h")
    if args.plot:
        plot_fits(vehicle, model, args.plot)
        print(f"  figure: {args.plot}")
    return 0


def motor_efficiency_figures(vehicle, motor):
    """Peak motoring efficiency over the torque-speed envelope, and the lowest efficiency
    at 10-25 % of rated torque between 2000 and 6000 rpm (the usual light-load check)."""
    speed = np.linspace(10.0, motor.max_speed, 150)
    rated = float(vehicle.motor_max_torque.y.max())
    torque = np.linspace(0.01, 1.0, 150) * rated
    eta = motor.efficiency_many(speed[:, None], torque[None, :])
    inside = torque[None, :] <= np.array([motor.max_torque(w) for w in speed])[:, None]
    light_speed = np.linspace(2000, 6000, 41) * np.pi / 30
    light_torque = np.linspace(0.10, 0.25, 16) * rated
    light = motor.efficiency_many(light_speed[:, None], light_torque[None, :])
    return float(np.nanmax(np.where(inside, eta, np.nan))), float(np.nanmin(light))


def plot_fits(vehicle, model, path):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    engine, motor, battery = component_models(vehicle)
    fig, axes = plt.subplots(2, 3, figsize=(16, 8))
    ax = axes[0, 0]
    fuel = vehicle.engine_fuel_rate
    for index in range(0, len(fuel.speed), 2):
        speed = fuel.speed[index]
        inside = fuel.torque <= engine.max_torque(speed) + 1e-9
        line, = ax.plot(fuel.torque[inside], fuel.values[index, inside] * 1e3, 'o', ms=4)
        torque = np.linspace(0, engine.max_torque(speed), 20)
        ax.plot(torque, model.fuel_rate(speed, torque) * 1e3, '-', color=line.get_color(),
                label=f'{speed:.0f} rad/s')
    ax.set(xlabel='engine torque [N m]', ylabel='fuel rate [g/s]',
           title='engine: map (o) and convex piecewise-affine fit')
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
    ax = axes[0, 2]
    speed = np.linspace(5.0, motor.max_speed, 120)
    torque = np.linspace(vehicle.motor_min_torque.y.min(), vehicle.motor_max_torque.y.max(), 120)
    eta = motor.efficiency_many(speed[:, None], torque[None, :])
    limits = np.array([[motor.min_torque(w), motor.max_torque(w)] for w in speed])
    inside = (torque[None, :] >= limits[:, :1]) & (torque[None, :] <= limits[:, 1:])
    eta = np.where(inside & (np.abs(torque[None, :]) > 5.0), eta, np.nan)
    contours = ax.contourf(speed * 30 / np.pi, torque, eta.T, levels=[0.5, 0.7, 0.8, 0.85, 0.88, 0.9, 0.92, 0.94, 0.96],
                           cmap='viridis')
    fig.colorbar(contours, ax=ax, label='efficiency')
    ax.plot(speed * 30 / np.pi, limits[:, 1], 'k-', lw=1)
    ax.plot(speed * 30 / np.pi, limits[:, 0], 'k-', lw=1)
    ax.set(xlabel='motor speed [rpm]', ylabel='motor torque [N m]',
           title='motor + inverter efficiency')
    ax = axes[1, 2]
    spin_speed = np.linspace(0.0, motor.max_speed, 50)
    ax.plot(spin_speed, motor.loss_model.spin_loss(spin_speed), '-', label='spin loss, inverter idle (k1 w + k2 w^2)')
    ax.plot(spin_speed, motor.electric_power_many(spin_speed, np.zeros_like(spin_speed)), '--',
            label='zero torque, inverter active (map)')
    ax.set(xlabel='motor speed [rad/s]', ylabel='loss [W]', title='motor losses at zero torque')
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == '__main__':
    sys.exit(main())
