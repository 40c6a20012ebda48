"""Readers of other simulation codes' snapshot files (private).

See :mod:`bullseye.snapshots.importers`.

Each reader opens a set of files as one snapshot and exposes
:class:`~bullseye.snapshots._formats.common.ForeignHeader` plus ``chunks(n)``, which
yields particles in bullseye's units (comoving Mpc/h, peculiar km/s, uint64
ids) a bounded number at a time, so that a 512^3 snapshot never needs to be
in memory at once. Each takes the user's header values
(:class:`~bullseye.snapshots._formats.common.GivenHeader`) and applies them by
one rule, :func:`~bullseye.snapshots._formats.common.resolve_header`: they fill
what a header leaves 0 or absent (IC files) and replace what it sets.
"""
