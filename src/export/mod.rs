//! Exporters: PNG renders, GIF animations, OBJ/GLB meshes and the browser viewer.

pub mod font;
