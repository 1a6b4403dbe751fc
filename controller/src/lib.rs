//! The DWA local controller that drives the robot along NavOne's waypoints in the world
//! frame of `navone-runtime`; its parts land with their issues.
