"""Stage 3, fields: redshift space, bias tagging, density meshes, smoothed slices and
the Kaiser multipoles of the 3-D field."""
