"""SigmaQ's HTTP service: validation, persistence and job scheduling around :mod:`core`."""
