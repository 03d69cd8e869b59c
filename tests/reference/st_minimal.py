"""A minimal safetensors reader and writer (numpy only) for the PyTorch reference.

The format: an 8-byte little-endian u64 N, then N bytes of JSON header
{name: {"dtype": ..., "shape": [...], "data_offsets": [begin, end]}, "__metadata__": {str: str}},
then the raw little-endian tensor data; offsets are relative to the start of the data section.

This is a private stand-in so that gcray_reference.py and its tools do not depend on the
safetensors package (not installed here) or on the project's shared reader.
"""

import json
import struct

import numpy as np

_DTYPES = {
    "F64": np.dtype("<f8"),
    "F32": np.dtype("<f4"),
    "F16": np.dtype("<f2"),
    "I64": np.dtype("<i8"),
    "I32": np.dtype("<i4"),
    "I16": np.dtype("<i2"),
    "I8": np.dtype("i1"),
    "U8": np.dtype("u1"),
    "BOOL": np.dtype("?"),
}


def _dtype_name(dt):
    """The safetensors name of a numpy dtype (any byte order), or None."""
    for name, ref in _DTYPES.items():
        if ref.kind == dt.kind and ref.itemsize == dt.itemsize:
            return name
    return None


def read(path):
    """Returns (tensors, metadata): a dict name -> numpy array (a copy) and the metadata dict."""
    with open(path, "rb") as f:
        blob = f.read()
    if len(blob) < 8:
        raise ValueError(f"{path}: too short for a safetensors file")
    (n,) = struct.unpack("<Q", blob[:8])
    if 8 + n > len(blob):
        raise ValueError(f"{path}: header length {n} runs past the end of the file")
    header = json.loads(blob[8:8 + n].decode("utf-8"))
    data = memoryview(blob)[8 + n:]
    metadata = header.pop("__metadata__", None) or {}
    tensors = {}
    for name, info in header.items():
        dtype = info["dtype"]
        if dtype not in _DTYPES:
            raise ValueError(f"{path}: tensor {name!r} has unsupported dtype {dtype}")
        dt = _DTYPES[dtype]
        shape = [int(s) for s in info["shape"]]
        begin, end = (int(o) for o in info["data_offsets"])
        count = int(np.prod(shape)) if shape else 1
        if end - begin != count * dt.itemsize or end > len(data) or begin < 0:
            raise ValueError(f"{path}: tensor {name!r} has bad data_offsets {begin}..{end}")
        arr = np.frombuffer(data[begin:end], dtype=dt).reshape(shape).copy()
        tensors[name] = arr
    return tensors, metadata


def write(path, tensors, metadata=None):
    """Writes a dict name -> numpy array (or anything np.asarray takes) with str metadata."""
    header = {}
    chunks = []
    offset = 0
    for name in sorted(tensors):
        arr = np.asarray(tensors[name])
        key = _dtype_name(arr.dtype)
        if key is None:
            raise ValueError(f"tensor {name!r}: dtype {arr.dtype} not supported")
        raw = np.ascontiguousarray(arr, dtype=_DTYPES[key]).tobytes()
        header[name] = {"dtype": key, "shape": list(arr.shape),
                        "data_offsets": [offset, offset + len(raw)]}
        chunks.append(raw)
        offset += len(raw)
    if metadata:
        header["__metadata__"] = {str(k): str(v) for k, v in metadata.items()}
    text = json.dumps(header, separators=(",", ":")).encode("utf-8")
    text += b" " * ((8 - len(text) % 8) % 8)  # keep the data section 8-byte aligned
    with open(path, "wb") as f:
        f.write(struct.pack("<Q", len(text)))
        f.write(text)
        for raw in chunks:
            f.write(raw)
