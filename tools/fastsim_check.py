"""The plant's road loads against FASTSim 3 (NREL's vehicle simulator, an independent code).

The same car (mass, drag coefficient, frontal area, rolling resistance, wheel radius and
inertia from the vehicle file), the same motion (the speed the plant achieved at 100 Hz on
a CDCS run) and the same grade (the plant's grade profile at the car's position): the
energy each code integrates for aerodynamic drag, rolling resistance, climbing and the
kinetic energy of the car and its wheels. The plant books them in its energy ledger (drag
at the step's start speed times its mean speed, the others at the mean speed); FASTSim's
SimDrive from each step's mean speed. Two differences of FASTSim's physics are known and
left in: its climbing force is m g times the slope where the plant's is m g sin(atan(slope)),
and its drag takes air of its own default density (22 C at 180 m), which is read from its
drag power and scaled to the vehicle's density (drag is linear in density in both codes).

FASTSim's powertrain only carries the motion: a BEV of its resources with the motor's and
battery's power raised and the tyres' friction limit lifted (the plant has none) so that
the trace is met from its first step on (checked), never part of what is compared.

Usage: python tools/fastsim_check.py [--bags bags] [--seconds S] prints the table of every
shipped validation trip (tools/results.py puts it in docs/results.md).
"""

import argparse
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CARRIER = '2022_Renault_Zoe_ZE50_R135.yaml'     # FASTSim's resource vehicle whose powertrain carries the motion
# FASTSim starts from rest where a trip starts rolling (0.05 m/s): its first step then
# accelerates at up to 5.8 m/s^2, past its tyres' friction limit (the plant has none)
WHEEL_FRICTION = 10.0
TERMS = (('aero', 'aero_loss', 'energy_drag_joules'), ('rolling', 'rolling_loss', 'energy_rr_joules'),
         ('climbing', 'climbing_work', 'energy_ascent_joules'),
         ('kinetic', 'kinetic_change', ('energy_accel_joules', 'energy_whl_inertia_joules')))


def plant_run(model, trip, initial_soc=0.4):
    """A CDCS run of ``trip`` in the plant, traced at every step: its energy ledger (J by
    field), the achieved speed and the grade (slope) at each step's start position."""
    from phev_core.road import GradeProfile
    from phev_ecms.controller import EcmsController
    from phev_ecms.ecms import ECMS
    from phev_ecms.equivalence import LAWS, LawSettings
    from phev_plant_sim.plant import PlantConfig, simulate

    controller = EcmsController(ECMS(model), LAWS['cdcs'].from_plan(None, LawSettings()))
    result = simulate(model.vehicle, trip, controller, PlantConfig(initial_soc=initial_soc), trace_every=1)
    grade = GradeProfile(trip)
    slopes = np.array([math.tan(grade.at(position)) for position in result.trace['position_m']])
    energy = result.energy if isinstance(result.energy, dict) else vars(result.energy)
    return energy, np.asarray(result.trace['time_s']), np.asarray(result.trace['speed_mps']), slopes


def fastsim_energies(vehicle, time_s, speed_mps, slope):
    """FASTSim's road-load energies (J, by its history's names) over the motion, and the
    air density its drag used (kg/m^3)."""
    import fastsim

    carrier = fastsim.Vehicle.from_resource(CARRIER).to_dict()
    carrier['mass_kilograms'] = vehicle.mass
    carrier['chassis'].update(drag_coef=vehicle.drag_coefficient, frontal_area_square_meters=vehicle.frontal_area,
                              wheel_rr_coef=vehicle.rolling_resistance, wheel_radius_meters=vehicle.wheel_radius,
                              num_wheels=4, wheel_inertia_kilogram_square_meters=vehicle.wheel_inertia / 4.0,
                              wheel_fric_coef=WHEEL_FRICTION)
    powertrain = carrier['pt_type']['BEV']
    for component in (powertrain['em'], powertrain['res']):
        component['pwr_out_max_watts'] *= 4.0
    powertrain['res']['energy_capacity_joules'] *= 4.0
    carrier['state']['speed_ach_meters_per_second'] = float(speed_mps[0])      # a trip may start rolling
    cycle = fastsim.Cycle.from_dict({'time_seconds': time_s.tolist(), 'speed_meters_per_second': speed_mps.tolist(),
                                     'grade': slope.tolist(), 'init_elev_meters': 0.0})
    drive = fastsim.SimDrive(fastsim.Vehicle.from_dict(carrier), cycle)
    drive.run()
    history = drive.to_dict()['veh']['history']
    achieved = np.asarray(history['speed_ach_meters_per_second'])
    missed = np.max(np.abs(achieved[1:] - speed_mps[1:]))       # from the first step: it starts from rest
    if missed > 1e-6:
        raise RuntimeError(f"FASTSim missed the trace by {missed:.3g} m/s")
    mean_speed = 0.5 * (achieved[1:] + achieved[:-1])
    moving = np.nonzero(mean_speed > 1.0)[0]
    drag_power = np.asarray(history['pwr_drag_watts'])[1:]
    density = float(np.median(drag_power[moving] / (0.5 * vehicle.drag_coefficient * vehicle.frontal_area
                                                    * mean_speed[moving] ** 3)))
    return {name: float(values[-1]) for name, values in history.items() if name.startswith('energy_')}, density


def compare(vehicle_model, trip):
    """One trip's row: {term: (plant J, FASTSim J)} and FASTSim's drag density."""
    energy, time_s, speed, slope = plant_run(vehicle_model, trip)
    fastsim, density = fastsim_energies(vehicle_model.vehicle, time_s, speed, slope)
    rows = {}
    for term, ledger_field, fastsim_fields in TERMS:
        fields = fastsim_fields if isinstance(fastsim_fields, tuple) else (fastsim_fields,)
        theirs = sum(fastsim[f] for f in fields)
        if term == 'aero':
            theirs *= vehicle_model.vehicle.air_density / density
        rows[term] = (energy[ledger_field], theirs)
    return rows, density


def validation_trips(bags, seconds=0.0):
    """(route, trip) of every shipped validation trip, cut to ``seconds`` when > 0."""
    from phev_core.scenario import load_scenario
    from phev_core.trip import trip_segment
    from phev_core.trip_bag import read_trip_bag

    for path in sorted(Path(bags).glob('*/scenario.yaml')):
        scenario = load_scenario(path)
        for name in scenario.validation:
            trip = read_trip_bag(path.parent / name)
            yield path.parent.name, trip_segment(trip, seconds) if seconds > 0 else trip


def table_lines(bags=ROOT / 'bags', seconds=0.0, log=print):
    """The markdown section: per trip, each road load in the plant and in FASTSim and the
    difference in % of FASTSim's aero + rolling energy (what the car dissipates on the road)."""
    from phev_core.quasi_static import fit_quasi_static_model
    from phev_core.vehicle import default_vehicle_path, load_vehicle

    model = fit_quasi_static_model(load_vehicle(default_vehicle_path()))
    lines = ['## The road loads against FASTSim', '',
             "The plant's road-load energies on a CDCS run of each validation trip against FASTSim 3.1's "
             "(`python tools/fastsim_check.py`): the same car (phev_core's Table 1 vehicle), the same motion (the "
             "speed the plant achieved, at 100 Hz) and grade. MJ, plant / FASTSim; the difference in % of FASTSim's "
             "aero + rolling energy. FASTSim's drag is scaled from its own air density to the vehicle's; its "
             "climbing force is m g slope, the plant's m g sin(atan(slope)) (how: the tool's docstring).", '',
             '| route | trip | km | aero | rolling | climbing | kinetic (car and wheels) | largest difference |',
             '|---|---|---|---|---|---|---|---|']
    worst, density = 0.0, math.nan
    for route, trip in validation_trips(bags, seconds):
        rows, density = compare(model, trip)
        scale = rows['aero'][1] + rows['rolling'][1]
        largest = max(abs(ours - theirs) for ours, theirs in rows.values()) / scale * 100.0
        worst = max(worst, largest)
        lines.append(f"| {route} | {trip.name} | {trip.distance_m[-1] / 1000:.1f} | " + ' | '.join(
            f"{ours / 1e6:.3f} / {theirs / 1e6:.3f}" for ours, theirs in rows.values()) + f" | {largest:.2f} % |")
        log(f"fastsim_check: {route} {trip.name}: largest difference {largest:.2f} %", flush=True)
    lines += ['', f"Largest difference over the trips: {worst:.2f} % of the aero + rolling energy. FASTSim's drag "
                  f"used air of {density:.4f} kg/m^3, scaled to {model.vehicle.air_density:g}."]
    return lines


def main(argv=None):
    parser = argparse.ArgumentParser(prog='fastsim_check', description=__doc__.split('\n\n')[0])
    parser.add_argument('--bags', default=str(ROOT / 'bags'), help='folder of route folders (default: bags/)')
    parser.add_argument('--seconds', type=float, default=0.0, help='only the first S s of each trip (default: all)')
    args = parser.parse_args(argv)
    if not math.isfinite(args.seconds) or args.seconds < 0:
        parser.error(f"--seconds = {args.seconds}: a duration >= 0")
    print('\n'.join(table_lines(args.bags, args.seconds)))
    return 0


if __name__ == '__main__':
    sys.exit(main())
