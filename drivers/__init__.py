"""Instrument drivers: the DAQ protocol and backends, the TREK amplifier, the Keyence laser.

`drivers/sim/` is the virtual bench: one plant (amplifier → actuator → laser) shared by the
simulated DAQ and the virtual NI-DAQmx device server. Drivers never import `labrig`.
"""
