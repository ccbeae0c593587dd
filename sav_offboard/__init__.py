"""sav-offboard: flight software for a Soft Aerial Vehicle (DOMPC over MAVLink)."""

__version__ = "0.1.0"
