"""Ocean simulator: PyBullet physics, seafloor, UUV/USV dynamics, sensors, the sim clock.

Pure core: terrain.py, dynamics.py, world.py (World API, usable without Zenoh),
sensors/, commands.py, core.py. Shell: __main__.py.
"""
