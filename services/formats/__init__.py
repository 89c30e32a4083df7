"""File formats shared by the import and the export, one module per format: `axes` (units and
vertical axes of the lab formats), `opensim` (.trc markers, .mot / .sto storages). They import
numpy and each other only."""
