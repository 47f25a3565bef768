"""The virtual bench: a plant built on `models`, and simulated instruments sharing it."""
