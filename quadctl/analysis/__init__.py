"""Stability analysis: closed-loop construction, modes, margins, nonlinear verification, the report."""
