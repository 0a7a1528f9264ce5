"""The built-in 3-D simulator: houses, meshes, rendering and the navigable grid."""
