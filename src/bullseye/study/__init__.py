"""Stage 5, the study: its config, the task graph that runs it (locally or on Dask),
and the tables, figures and report made from the results."""
