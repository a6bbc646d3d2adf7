"""UUV autopilot: MAVLink mission server, LOS guidance and PID control (issue #5)."""
