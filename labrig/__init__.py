"""labrig: the resonance-and-stiffness test bench for cylindrical DEAs (application layer)."""

__version__ = "0.1.0"
