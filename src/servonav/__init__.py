"""servonav: localization-free visual navigation from a prior model of the scene.

The Servo Navigation Architecture (SNA), its photometric instantiation (PNS) and Photometric
Teach & Repeat (PT&R), after Rodriguez Martinez (2020).
"""

__version__ = "0.1.0"
