#!/usr/bin/env python3
"""The safetensors format in pure Python (json + struct + numpy, tensors handed out as torch
tensors), for the PyTorch reference of tests/reference/ to load gcray's checkpoints and write
tensors gcray reads, without the `safetensors` package (Debian does not ship it).

Format: an 8-byte little-endian header length N, N bytes of JSON
{name: {"dtype", "shape", "data_offsets": [begin, end]}, "__metadata__": {str: str}} (padded with
spaces), then the tensors' raw little-endian bytes, which must tile the data section exactly.

As a program it is the CTest test io.safetensors_pytorch:
    safetensors_io.py interop <io_test_safetensors binary>
runs the binary's SafeTensorsInterop.WriteForPython, checks those files here, writes one for the
binary's SafeTensorsInterop.ReadFromPython and runs that. Exit code 77 (skipped) without numpy or
torch.
"""

import json
import os
import struct
import subprocess
import sys
import tempfile

SKIP = 77

try:
    import numpy as np
    import torch
except ImportError as e:  # the module is useless without them; the test reports a skip
    if __name__ == "__main__":
        print(f"SKIP: {sys.executable} cannot import numpy and torch ({e}); install "
              "python3-numpy python3-torch or configure with -DGCRAY_PYTHON=<python3 with them>")
        sys.exit(SKIP)
    raise

# safetensors dtype -> (numpy little-endian dtype, torch dtype)
DTYPES = {
    "F64": (np.dtype("<f8"), torch.float64),
    "F32": (np.dtype("<f4"), torch.float32),
    "F16": (np.dtype("<f2"), torch.float16),
    "I64": (np.dtype("<i8"), torch.int64),
    "I32": (np.dtype("<i4"), torch.int32),
    "U8": (np.dtype("u1"), torch.uint8),
}
TORCH_TO_DTYPE = {t: name for name, (_, t) in DTYPES.items()}
METADATA = "__metadata__"


class FormatError(ValueError):
    pass


def loads(data: bytes, source: str = "<bytes>"):
    """(tensors: dict name -> torch.Tensor in header order, metadata: dict) of a file's bytes,
    validated as strictly as gcray's reader (io/safetensors.cpp)."""
    if len(data) < 8:
        raise FormatError(f"{source}: {len(data)} bytes, shorter than the 8-byte header length")
    (n,) = struct.unpack("<Q", data[:8])
    if n > len(data) - 8:
        raise FormatError(f"{source}: header length {n} beyond the file ({len(data)} bytes)")

    def no_duplicates(pairs):
        keys = [k for k, _ in pairs]
        if len(keys) != len(set(keys)):
            raise FormatError(f"{source}: repeated key in the header")
        return dict(pairs)

    try:
        header = json.loads(data[8:8 + n].decode("utf-8"), object_pairs_hook=no_duplicates)
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise FormatError(f"{source}: the header is not JSON: {e}") from None
    if not isinstance(header, dict):
        raise FormatError(f"{source}: the header is not an object")
    body = memoryview(data)[8 + n:]

    metadata = header.pop(METADATA, None)
    metadata = {} if metadata is None else metadata
    if not isinstance(metadata, dict) or not all(isinstance(v, str) for v in metadata.values()):
        raise FormatError(f"{source}: {METADATA} is not an object of strings")
    tensors, ranges = {}, []
    for name, entry in header.items():
        where = f"{source}: tensor {name!r}"
        if not isinstance(entry, dict) or not {"dtype", "shape", "data_offsets"} <= entry.keys():
            raise FormatError(f"{where}: not an object with dtype, shape and data_offsets")
        dtype, shape, offsets = entry["dtype"], entry["shape"], entry["data_offsets"]
        if dtype not in DTYPES:
            raise FormatError(f"{where}: unsupported dtype {dtype!r}")
        if not isinstance(shape, list) or not all(
                isinstance(d, int) and not isinstance(d, bool) and d >= 0 for d in shape):
            raise FormatError(f"{where}: shape {shape!r} is not a list of integers >= 0")
        if (not isinstance(offsets, list) or len(offsets) != 2
                or not all(isinstance(o, int) and not isinstance(o, bool) and o >= 0
                           for o in offsets)
                or offsets[0] > offsets[1]):
            raise FormatError(f"{where}: data_offsets {offsets!r} are not [begin, end]")
        np_dtype, _ = DTYPES[dtype]
        count = int(np.prod(shape, dtype=np.int64)) if shape else 1
        begin, end = offsets
        if end - begin != count * np_dtype.itemsize:
            raise FormatError(f"{where}: {end - begin} bytes for {dtype} {shape}")
        if end > len(body):
            raise FormatError(f"{where}: beyond the data section ({len(body)} bytes)")
        ranges.append((begin, end, name))
        if count == 0:  # frombuffer refuses an offset at the very end of the buffer
            array = np.zeros(shape, dtype=np_dtype)
        else:
            array = np.frombuffer(body, dtype=np_dtype, count=count, offset=begin).reshape(shape)
        tensors[name] = torch.from_numpy(array.copy())
    covered = 0
    for begin, end, name in sorted(ranges):
        if begin != covered:
            raise FormatError(f"{source}: tensor {name!r} overlaps another or leaves a gap")
        covered = end
    if covered != len(body):
        raise FormatError(f"{source}: {len(body) - covered} bytes after the last tensor")
    return tensors, metadata


def load(path: str):
    """(tensors, metadata) of a .safetensors file."""
    with open(path, "rb") as f:
        return loads(f.read(), path)


def dumps(tensors, metadata=None) -> bytes:
    """The bytes of a file holding `tensors` (dict name -> torch.Tensor or numpy array) in their
    order, laid out as gcray's writer does: compact JSON, "__metadata__" first when given, header
    padded with spaces to a multiple of 8."""
    header, chunks, offset = {}, [], 0
    if metadata:
        header[METADATA] = {str(k): str(v) for k, v in metadata.items()}
    for name, t in tensors.items():
        if isinstance(t, torch.Tensor):
            if t.dtype not in TORCH_TO_DTYPE:
                raise FormatError(f"tensor {name!r}: unsupported torch dtype {t.dtype}")
            dtype = TORCH_TO_DTYPE[t.dtype]
            array = t.detach().cpu().contiguous().numpy()
        else:
            array = np.asarray(t)
            dtype = next((k for k, (d, _) in DTYPES.items() if d == array.dtype.newbyteorder("<")),
                         None)
            if dtype is None:
                raise FormatError(f"tensor {name!r}: unsupported numpy dtype {array.dtype}")
        raw = np.ascontiguousarray(array, dtype=DTYPES[dtype][0]).tobytes()
        header[name] = {"dtype": dtype, "shape": list(array.shape),
                        "data_offsets": [offset, offset + len(raw)]}
        chunks.append(raw)
        offset += len(raw)
    text = json.dumps(header, separators=(",", ":"), ensure_ascii=False).encode("utf-8")
    text += b" " * (-len(text) % 8)
    return struct.pack("<Q", len(text)) + text + b"".join(chunks)


def save(path: str, tensors, metadata=None):
    """Writes dumps(tensors, metadata) to `path` through a temporary sibling and a rename."""
    tmp = f"{path}.tmp-{os.getpid()}"
    with open(tmp, "wb") as f:
        f.write(dumps(tensors, metadata))
    os.replace(tmp, path)


# ----------------------------------------------------------------------------------------------
# CTest io.safetensors_pytorch: the counterpart of SafeTensorsInterop.* in
# tests/io/test_safetensors.cpp; the values here are the ones computed there.

def _bits_f32(values):
    return np.asarray(values, dtype=np.uint32).view(np.float32)


def _expect(cond, what):
    if not cond:
        raise AssertionError(what)


def _same_bits(a: torch.Tensor, b: torch.Tensor, what):
    _expect(a.dtype == b.dtype and a.shape == b.shape,
            f"{what}: {a.dtype} {list(a.shape)} vs {b.dtype} {list(b.shape)}")
    view = {torch.float32: torch.int32, torch.float16: torch.int16, torch.float64: torch.int64}
    if a.dtype in view:
        a, b = a.view(view[a.dtype]), b.view(view[b.dtype])
    diff = (a != b).nonzero()
    _expect(len(diff) == 0, f"{what}: {len(diff)} elements differ, the first at {diff[:1].tolist()}")


def _check_cpp_files(folder):
    tensors, metadata = load(os.path.join(folder, "cpp.safetensors"))
    _expect(list(tensors) == ["f32", "f64", "i32", "i64", "u8", "scalar", "empty"],
            f"tensor order {list(tensors)}")
    _expect(metadata == {"config": '{"a": 1}', "unicode": "gr\u00f6\u00dfe \u2713"},
            f"metadata {metadata}")
    f32 = ((np.arange(24, dtype=np.float32) - np.float32(11)) * np.float32(0.375))
    f32[:5] = _bits_f32([0x80000000, 0x00000001, 0x7F7FFFFF, 0x7F800000, 0x7FC00001])
    _same_bits(tensors["f32"], torch.from_numpy(f32.reshape(2, 3, 4)), "f32")
    _same_bits(tensors["f64"], torch.tensor([0.1, -1e300, 5e-324, 3.141592653589793, -0.0],
                                            dtype=torch.float64), "f64")
    i32 = torch.tensor([-2**31, -1, 0, 1, 123456789, 2**31 - 1], dtype=torch.int32).reshape(3, 2)
    _same_bits(tensors["i32"], i32, "i32")
    _same_bits(tensors["i64"], torch.tensor([-2**63, -1, 2**40 + 3, 2**63 - 1]), "i64")
    _same_bits(tensors["u8"], torch.arange(256, dtype=torch.uint8).reshape(16, 16), "u8")
    _same_bits(tensors["scalar"], torch.tensor(42.5), "scalar")
    _same_bits(tensors["empty"], torch.zeros(0, 3), "empty")
    with open(os.path.join(folder, "cpp.safetensors"), "rb") as f:
        (n,) = struct.unpack("<Q", f.read(8))
    _expect(n % 8 == 0, f"header length {n} is not a multiple of 8")

    # F32 stored as F16 by gcray against torch's own rounding of the same values.
    tensors, _ = load(os.path.join(folder, "cpp_f16.safetensors"))
    scattered = _bits_f32((np.arange(20000, dtype=np.uint64) * 0x9E3779B1) % 2**32)
    scattered = scattered[np.isfinite(scattered) & (np.abs(scattered) < 65504)]
    halves = np.arange(0x7C00, dtype=np.uint16).view(np.float16).astype(np.float32)
    midpoints = (halves[:-1] + halves[1:]) / np.float32(2)
    halved = torch.from_numpy(np.concatenate([scattered, midpoints]))
    _expect(tensors["halved"].dtype == torch.float16, f"halved is {tensors['halved'].dtype}")
    _same_bits(tensors["halved"], halved.half(), "halved (gcray's f16 rounding vs torch's)")
    _same_bits(tensors["i32"], i32, "i32 next to F16")


def _write_for_cpp(folder):
    gen = torch.Generator().manual_seed(5)
    f16_all = torch.arange(65536, dtype=torch.int32).to(torch.int16).view(torch.float16)
    f64 = torch.randn(1000, generator=gen, dtype=torch.float64) * torch.pow(
        10.0, torch.randint(-30, 30, (1000,), generator=gen).double())
    save(os.path.join(folder, "python.safetensors"), {
        "f16_all": f16_all,
        "f16_all_as_f32": f16_all.float(),
        "f64_random": f64,
        "f64_random_as_f32": f64.float(),
        "i64": torch.arange(-5, 5),
        "i32": (torch.arange(6, dtype=torch.int32) * 1000 - 2500).reshape(2, 3),
        "u8": np.arange(256, dtype=np.uint8).reshape(16, 16),
        "scalar": torch.tensor(3.25),
        "empty": torch.zeros(2, 0, dtype=torch.float16),
        "weight": (torch.arange(12, dtype=torch.float32) * 0.5 - 1).reshape(3, 4),
    }, {"written_by": "safetensors_io.py", "torch": torch.__version__})
    # Our own reader takes what our writer wrote.
    back, _ = load(os.path.join(folder, "python.safetensors"))
    _same_bits(back["f16_all"], f16_all, "python round trip")


def _run_gtest(binary, test, folder):
    env = dict(os.environ, GCRAY_SAFETENSORS_INTEROP=folder)
    r = subprocess.run([binary, f"--gtest_filter={test}"], env=env, capture_output=True, text=True)
    sys.stdout.write(r.stdout)
    sys.stderr.write(r.stderr)
    _expect(r.returncode == 0, f"{test} failed (exit code {r.returncode})")
    _expect("[  PASSED  ] 1 test" in r.stdout and "SKIPPED" not in r.stdout,
            f"{test} did not run and pass")


def interop(binary):
    with tempfile.TemporaryDirectory(prefix="gcray-safetensors-") as folder:
        _run_gtest(binary, "SafeTensorsInterop.WriteForPython", folder)
        _check_cpp_files(folder)
        print("python read gcray's files: ok")
        _write_for_cpp(folder)
        _run_gtest(binary, "SafeTensorsInterop.ReadFromPython", folder)
        print("gcray read python's file: ok")
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 3 or sys.argv[1] != "interop":
        sys.exit(f"usage: {sys.argv[0]} interop <io_test_safetensors binary>")
    sys.exit(interop(sys.argv[2]))
