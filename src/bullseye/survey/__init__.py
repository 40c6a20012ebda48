"""Stage 5, survey geometry: observer-centred mock catalogues, real redshift catalogues,
planar slabs through the observer and the paper's statistics in the survey's own wedges."""
