"""Python client of the NavOne robot runtime.

`navone.messages` holds every message the runtime's processes exchange as a ctypes
structure (checked against the Rust definitions by the package's tests); `navone.Loop`
connects to one running loop (a namespace) over iceoryx2's own Python bindings.
"""

from .loop import Loop, Map, Plan, Pose, Status
from . import messages

__all__ = ["Loop", "Map", "Plan", "Pose", "Status", "messages"]
