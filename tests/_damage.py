"""Damage an HDF5 file on disk as a bad disk or a bad copy would: bytes of a dataset's stored
data overwritten with zeros, its metadata intact (so that only a checksum can tell)."""

import h5py


def zero_dataset_bytes(path, name, n_bytes):
    """Overwrite ``n_bytes`` of dataset ``name``'s stored data, from its middle chunk, with 0.

    Returns the number of bytes zeroed (at most the data stored from that chunk on).
    """
    with h5py.File(path, "r") as f:
        dataset = f[name]
        if dataset.chunks is None:
            starts = [(dataset.id.get_offset(), dataset.id.get_storage_size())]
        else:
            chunks = [dataset.id.get_chunk_info(i) for i in range(dataset.id.get_num_chunks())]
            starts = [(c.byte_offset, c.size) for c in sorted(chunks, key=lambda c: c.byte_offset)]
    middle = len(starts) // 2
    # Zero whole chunks from the middle one on, never past the dataset's last stored byte.
    remaining, spans = n_bytes, []
    for offset, size in starts[middle:]:
        spans.append((offset, min(size, remaining)))
        remaining -= spans[-1][1]
        if remaining <= 0:
            break
    with open(path, "r+b") as f:
        for offset, size in spans:
            f.seek(offset)
            f.write(bytes(size))
    return n_bytes - max(remaining, 0)
