"""Stage 4, statistics: filling-factor thresholds, path lengths, percolation, the
per-slice table of both, and the tests between ensembles."""
