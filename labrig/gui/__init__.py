"""The Qt desktop program (`labrig gui`): live trace, spectrum with the model, sweep, Fig. 3.

This package is the only place that imports Qt, and only its Qt modules do: the buffers,
decimation, spectrum, model overlay and the worker (`ring_buffer`, `decimate`, `spectrum`,
`overlay`, `worker`) are plain Python, so importing them (or this package) never loads Qt.
"""
