//! Exporters: PNG renders, GIF animations, OBJ/GLB meshes and the browser viewer.
//!
//! Every exporter takes a [`Trajectory`](crate::Trajectory) (or one state of it) and its
//! [`Topology`](crate::Topology):
//!
//! * [`render`]: software rasteriser, a state (or two side by side) as an image / PNG;
//! * [`gif`]: animated GIF of one run or two side by side;
//! * [`obj`]: OBJ sequence, one file per frame, with normals and UVs;
//! * [`glb`]: one glTF 2.0 binary with the whole animation as morph targets;
//! * [`viewer`]: one self-contained HTML file with a WebGL player;
//! * [`mesh`] and [`scalars`]: shared geometry (triangles, normals, UVs, bounds) and
//!   per-particle colouring (stretch, speed, distance; viridis).

pub mod font;
pub mod gif;
pub mod glb;
pub mod mesh;
pub mod obj;
pub mod render;
pub mod scalars;
pub mod viewer;
