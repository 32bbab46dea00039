//! Stereo geometry: cameras, rectification maps, triangulation.

pub mod camera;
