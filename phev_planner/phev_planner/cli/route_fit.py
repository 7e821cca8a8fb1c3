"""route_fit: fit the piecewise-linear route model (Sec. 4, Eq. 18) to a scenario's
training trips, print the fit errors, and draw it over the trips (the paper's Fig. 3)."""

import argparse
import sys

import numpy as np

from phev_core.errors import InputError
from phev_planner.scenario_route import fit_scenario_route
from phev_core.arguments import positive_float


def build_parser():
    parser = argparse.ArgumentParser(prog='route_fit', description=__doc__.split('\n\n')[0].replace('\n', ' '))
    parser.add_argument('--scenario', required=True, help='scenario YAML (names the training trips)')
    parser.add_argument('--segment-m', type=positive_float, default=100.0,
                        help='segment length (default %(default)s m)')
    parser.add_argument('--grid-m', type=positive_float, default=10.0, help='distance grid (default %(default)s m)')
    parser.add_argument('--plot', metavar='PNG', help='draw the fit over the trips into this PNG file')
    return parser


def main(argv=None):
    args = build_parser().parse_args(argv)
    try:
        scenario, fit = fit_scenario_route(args.scenario, args.segment_m, args.grid_m)
    except InputError as error:
        print(f"route_fit: error: {error}", file=sys.stderr)
        return 2
    model = fit.model
    print(f"route {model.route_id}: {len(fit.trip_names)} training trips ({', '.join(fit.trip_names)}), "
          f"{model.boundaries_m[-1] / 1000:.2f} km, {model.segments} segments of {model.segment_length.mean():.1f} m")
    print(f"  speed fit RMS error {fit.speed_rms:.2f} m/s ({fit.speed_rms * 3.6:.1f} km/h), altitude fit RMS error "
          f"{fit.altitude_rms:.2f} m, solved in {fit.solve_time_s:.2f} s")
    print(f"  travel time {model.travel_time.sum() / 60:.1f} min (stops clamped at {model.stop_speed} m/s); "
          f"grade {np.degrees(model.grade).min():.2f} to {np.degrees(model.grade).max():.2f} deg")
    if args.plot:
        plot(fit, args.plot)
        print(f"  figure: {args.plot}")
    return 0


def plot(fit, path):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    km = fit.grid_m / 1000
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(11, 7), sharex=True)
    for name, speed, altitude in zip(fit.trip_names, fit.speed_samples, fit.altitude_samples):
        top.plot(km, speed * 3.6, lw=0.7, alpha=0.6, label=name)
        bottom.plot(km, altitude, lw=0.7, alpha=0.6)
    boundaries = fit.model.boundaries_m / 1000
    top.plot(boundaries, fit.model.boundary_speed * 3.6, 'k-', lw=1.6, label='PWL route model')
    bottom.plot(boundaries, fit.model.boundary_altitude, 'k-', lw=1.6)
    top.set(ylabel='speed [km/h]', title=f'route {fit.model.route_id}: trips (aligned) and the PWL model, '
                                         f'{fit.model.segment_length.mean():.0f} m segments')
    bottom.set(xlabel='distance [km]', ylabel='GPS altitude [m]')
    top.legend(fontsize=7, loc='upper right')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == '__main__':
    sys.exit(main())
