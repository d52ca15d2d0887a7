"""Fluid fidelities: exact straight ducts (2D sections), 3D Stokes, 2D lubrication."""
