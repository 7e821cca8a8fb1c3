# The paper's Table 1 vehicle: a post-transmission parallel PHEV (motor on the front
# axle after the gearbox, engine through a clutch and a 5-speed automatic).
# Every quantity is "value unit"; the loader checks the unit and converts to SI.
# Maps are CSV files beside phev_core/maps (measured, ADVISOR / PyBaMM: see maps/README.md),
# scaled to the ratings below as described in docs/architecture.md "Vehicle description".
name: paper_table1
chassis:
  mass: 1720 kg
  frontal_area: 2.25 m^2
  drag_coefficient: 0.30
  rolling_resistance: 0.008
  wheel_radius: 0.3 m
  wheel_inertia: 4 kg m^2
  air_density: 1.2 kg/m^3
driveline:
  final_drive_ratio: 4.4
  final_drive_efficiency: 0.97
  gear_ratios: [2.6, 1.6, 1.0, 0.7, 0.5]
  gear_efficiencies: [0.90, 0.92, 0.94, 0.96, 0.98]   # 0.88 + 0.02 i, i = 1..5
electrical:
  aux_power: 200 W
  converter_efficiency: 0.95
battery:
  cells_in_series: 60
  cell_capacity: 37 Ah
  cell_resistance: 2.1 mOhm
  cell_nominal_voltage: 3.6 V
  cell_current_min: -320 A
  cell_current_max: 415 A
  soc_min: 0.25
  soc_max: 0.90
  ocv_map: ocv_LGM50_Chen2020.csv
engine:
  max_power: 65 kW
  max_power_speed: 520 rad/s
  max_torque: 137 Nm
  max_torque_speed: 393 rad/s
  idle_speed: 800 rpm            # not in Table 1: a usual idle for a 1.9 l four-cylinder
  torque_time_constant: 0.1 s    # not in Table 1: first-order lag of the torque response
  # not in Table 1: a warm restart uses about the fuel of 10 s of idling (L. Gaines, E. Rask,
  # G. Keller, "Which is greener: idle, or stop and restart?", Argonne National Laboratory,
  # TRB 2013 Annual Meeting; US DOE Vehicle Technologies Office, Fact of the Week #1239, 2022)
  restart_fuel_idle_time: 10 s
  fuel_map: engine_FC_SI95_fuel_map_gps.csv
  max_torque_map: engine_FC_SI95_max_torque.csv
motor:
  max_power: 70 kW
  max_torque: 458 Nm
  base_speed: 130 rad/s
  # not in Table 1: top speed of the motor. The scaled map ends at 737 rad/s (~181 km/h
  # on the 4.4 final drive); beyond it the torque limit continues at constant power.
  max_speed: 750 rad/s
  # Honda EV Plus PM motor (ADVISOR MC_PM49): measured in both quadrants, a light-load
  # efficiency typical of traction PMSMs (MC_PM58's 25 N m column is 0.70-0.75; see
  # docs/architecture.md "Motor"). Scaled: torque x 458/274.4, speed x 130/157.1.
  efficiency_map: motor_MC_PM49_eff_map.csv
  max_torque_map: motor_MC_PM49_max_torque.csv
