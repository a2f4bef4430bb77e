"""Sensor models: turn ground truth into what an autopilot's drivers would read, with seeded noise."""
