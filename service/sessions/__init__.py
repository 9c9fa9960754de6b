"""Capture sessions, their captures and the labelling results."""
