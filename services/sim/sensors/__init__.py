"""Sensor models: each samples the World's truth at its own rate and adds profile noise."""
