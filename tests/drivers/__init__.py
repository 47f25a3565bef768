"""Tests of the drivers package; daq_contract.py holds the shared Daq contract suite."""
