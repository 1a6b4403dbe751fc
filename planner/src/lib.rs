//! The NavOne planner: text encoder, network, path extractor (A*), training and evaluation.
//! It reads maps and episodes through `navone-runtime`; its parts land with their issues.
