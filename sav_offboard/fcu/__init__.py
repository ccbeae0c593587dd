"""The flight-controller link: MAVLink over pymavlink, with one flavour per autopilot."""
