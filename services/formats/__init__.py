"""File formats shared by the import and the export, one place per format: `axes` (units and
vertical axes of the lab formats), `opensim` (.trc markers, .mot / .sto storages), `c3d` (read
and write through ezc3d) and `bvh` (read any common skeleton, write ours). They import the
ground floor and the Motion clip only."""
