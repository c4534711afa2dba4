"""SITL scenarios (`dragon sitl`): the scripted ground station, scenarios and their criteria, the process runner."""
