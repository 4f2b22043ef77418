"""Real flights: flight logs read into quadeso's frames, replayed through its observers.

:class:`~quadeso.logs.flight.FlightLog` is a flight on one uniform time grid in quadeso's
frames and units; readers (PX4 ULog: :mod:`quadeso.logs.ulog`) make one, and the offline
disturbance estimate (:mod:`quadeso.logs.replay`) and the identification of the vehicle
(:mod:`quadeso.logs.identify`) read one.
"""

from quadeso.logs.flight import FlightLog, LogError

__all__ = ["FlightLog", "LogError"]
