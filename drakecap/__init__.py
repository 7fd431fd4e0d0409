"""drakecap: 3D biomechanics from one smartphone video, with Drake."""

__version__ = "0.1.0"
