"""Flights from disk (flight folders, imported real data) and from the synthetic world."""

from __future__ import annotations

from mlauvv.datasets.folder import load_flight, write_flight_folder

__all__ = ["load_flight", "write_flight_folder"]
