"""Synthetic datasets whose signals follow the objects' properties: a CY101 look-alike and a robot of its own."""
