"""Scripted ground-station operator: timed MAVLink commands to the UUV, by radio or through the USV's modem."""
