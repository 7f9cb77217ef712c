"""The MakeHuman source: its files, the template built from them, and random populations."""
