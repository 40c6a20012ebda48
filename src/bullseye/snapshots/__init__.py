"""Stage 2, snapshots: bullseye's HDF5 particle format (docs/snapshot-format.md) and
the importers of other codes' files (Gadget-2/3/4, AREPO, SWIFT, FastPM)."""
