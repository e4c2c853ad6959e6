"""Bridges from a study to a flight stack: frozen gains (YAML/JSON), a C header, PX4 parameters.

They sit on the study layer (DESIGN.md): each takes a loaded study, reads its designed
controller and report, and writes what a flight controller or a later analysis reads.
"""
