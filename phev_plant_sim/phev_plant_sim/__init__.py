"""phev_plant_sim: the forward plant (driver, longitudinal dynamics, gearbox, engine,
motor and battery maps) that replays trips, and the plant node."""
