"""COHBRA's control layers (vital, functional, deliberative) and a scripted stand-in for the vital layer."""
