"""The controllers and their scheduling. Imports ``sitl``; nothing of ``mavlink_io``."""
