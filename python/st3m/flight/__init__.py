"""Shared records of a flight: the flight log's exports (:mod:`st3m.flight.logexport`)."""
