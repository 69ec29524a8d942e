"""bestview_drake: best-view planning for robotic visual quality inspection on Drake."""

__version__ = "0.1.0"
