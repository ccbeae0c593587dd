"""``sav-offboard sysid``: the vehicle identified from its flight logs.

``series`` reads a flight (ours, or a PX4 / ArduPilot tlog) onto a uniform grid;
``fits`` holds the pure least-squares fits; ``identify`` runs them all on one or more
flights; ``report`` prints the table, writes the config overlay and the figure; ``cli``
is the command.
"""
