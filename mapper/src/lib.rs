//! The NavOne mapper: posed camera frames to the top-down RGB, semantic and occupancy maps
//! of a scene folder (`navone_runtime::TopDownMap`); its parts land with their issues.
