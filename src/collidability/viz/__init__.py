"""Plots (matplotlib) and meshcat playback."""
