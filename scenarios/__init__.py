"""Scenario files, their loader and validator, experiments and metrics, and the `simrob` CLI."""
