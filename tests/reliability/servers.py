"""The live servers of the reliability tests: bench/load/service.py's, on loopback."""

from bench.load.service import ROOT, Service, running_service, start_service

__all__ = ["ROOT", "Service", "running_service", "start_service"]
