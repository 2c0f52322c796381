#!/usr/bin/python3
"""Shared helpers for the xcv Python scripts (not a tool itself).

- repo_root(): the repository root, found from this file's location.
- atomic_write_text()/atomic_write_bytes(): temp file in the target directory + os.replace;
  save_figure(): a matplotlib figure as PNG through atomic_write_bytes.
- open_traces(): an HDF5 traces file of a given format, or exit naming it.
- dumps_json(): JSON text with full double precision (repr round-trips), numeric arrays kept on
  one line so weight matrices stay readable; NaN/Inf are refused.
- build_torch_mlp(), mlp_to_dict(), mlp_forward_numpy(): the 3 -> 64 -> 16 -> 2 network and
  the "mlp" JSON object that the C++ runtime reads:
      x_n = (x - input_mean) / input_std
      a1 = act(W1 x_n + b1); a2 = act(W2 a1 + b2); y = W3 a2 + b3
      h = y * output_std + output_mean
  weight is row-major [out][in], exactly torch.nn.Linear.weight.
"""

import json
import math
import os
import tempfile

import numpy as np

INPUT_NAMES = ["s", "slope", "depth"]
ACTIVATIONS = ("tanh", "relu", "linear")


def tune_malloc():
    """Keep glibc from mmap/munmap-ing every multi-MB torch temporary (page-fault storm that
    made full-batch training ~4x slower). No effect on results; silently skipped off glibc."""
    try:
        import ctypes
        libc = ctypes.CDLL("libc.so.6")
        libc.mallopt(-3, 256 << 20)  # M_MMAP_THRESHOLD
        libc.mallopt(-1, 512 << 20)  # M_TRIM_THRESHOLD
    except (OSError, AttributeError):
        pass


def repo_root():
    return os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def repo_path(*parts):
    return os.path.join(repo_root(), *parts)


def rel_to_root(path):
    """Path relative to the repo root if it lies inside it (for messages), else absolute."""
    ap = os.path.abspath(path)
    root = repo_root()
    if ap == root or ap.startswith(root + os.sep):
        return os.path.relpath(ap, root)
    return ap


def atomic_write_bytes(path, data):
    path = os.path.abspath(path)
    d = os.path.dirname(path)
    os.makedirs(d, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", suffix=".tmp", dir=d)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def open_traces(path, fmt, script):
    """The HDF5 traces file `path` opened for reading (h5py), after checking that its root
    attribute `format` is `fmt`; exits naming `script` and the file otherwise."""
    import sys

    import h5py
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        sys.exit(f"{script}: {path}: {e}")
    found = f.attrs.get("format", "")
    found = found.decode(errors="replace") if isinstance(found, bytes) else str(found)
    if found != fmt:
        f.close()
        sys.exit(f"{script}: {path}: not an {fmt} file (format {found!r})")
    return f


def save_figure(fig, path, dpi=110, script=None, note=""):
    """Writes the matplotlib figure `fig` to `path` as PNG atomically, closes it, says so
    ("wrote PATH" + note). A path that cannot be written exits naming `script` (default: the
    running script) and the file, not with a traceback."""
    import io
    import sys

    import matplotlib.pyplot as plt
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    try:
        atomic_write_bytes(path, buf.getvalue())
    except OSError as e:
        name = script or os.path.basename(sys.argv[0])
        sys.exit(f"{name}: {path}: cannot write: {e.strerror or e} (nothing written)")
    print("wrote", path + note)


def atomic_write_text(path, text):
    atomic_write_bytes(path, text.encode("utf-8"))


def _to_builtin(obj):
    """numpy / torch scalars and arrays -> plain Python (float, int, list)."""
    if hasattr(obj, "detach"):  # torch tensor
        obj = obj.detach().cpu().double().numpy() if obj.is_floating_point() else obj.cpu().numpy()
    if isinstance(obj, np.ndarray):
        return _to_builtin(obj.tolist())
    if isinstance(obj, (np.floating,)):
        return float(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, dict):
        return {str(k): _to_builtin(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_to_builtin(v) for v in obj]
    return obj


def _is_flat_scalar_list(v):
    return isinstance(v, list) and all(
        isinstance(e, (int, float, str, bool)) or e is None for e in v)


def _dump(v, indent, level, out):
    pad = " " * (indent * level)
    pad1 = " " * (indent * (level + 1))
    if isinstance(v, dict):
        if not v:
            out.append("{}")
            return
        out.append("{\n")
        items = list(v.items())
        for i, (k, e) in enumerate(items):
            out.append(pad1 + json.dumps(k) + ": ")
            _dump(e, indent, level + 1, out)
            out.append(",\n" if i + 1 < len(items) else "\n")
        out.append(pad + "}")
    elif isinstance(v, list):
        if _is_flat_scalar_list(v):
            out.append(json.dumps(v, allow_nan=False))
            return
        out.append("[\n")
        for i, e in enumerate(v):
            out.append(pad1)
            _dump(e, indent, level + 1, out)
            out.append(",\n" if i + 1 < len(v) else "\n")
        out.append(pad + "]")
    else:
        if isinstance(v, float) and not math.isfinite(v):
            raise ValueError("refusing to write a non-finite number to JSON")
        out.append(json.dumps(v, allow_nan=False))


def dumps_json(obj, indent=2):
    """JSON text; floats are written with repr (shortest string that round-trips a double)."""
    out = []
    _dump(_to_builtin(obj), indent, 0, out)
    out.append("\n")
    return "".join(out)


def write_json(path, obj):
    text = dumps_json(obj)
    json.loads(text)  # must parse back
    atomic_write_text(path, text)
    return len(text.encode("utf-8"))


# ---------------------------------------------------------------------------------------------
# The network


def build_torch_mlp(activation="tanh", dtype=None, sizes=(3, 64, 16, 2)):
    """nn.Sequential of Linear/activation with torch default init (seed before calling)."""
    import torch
    from torch import nn
    if activation not in ("tanh", "relu"):
        raise ValueError("hidden activation must be tanh or relu")
    dtype = dtype or torch.float64
    layers = []
    for i in range(len(sizes) - 1):
        # created directly in `dtype`, so float64 weights are not float32-representable
        layers.append(nn.Linear(sizes[i], sizes[i + 1], dtype=dtype))
        if i + 2 < len(sizes):
            layers.append(nn.Tanh() if activation == "tanh" else nn.ReLU())
    return nn.Sequential(*layers)


def mlp_to_dict(seq, activation, input_mean, input_std, output_mean, output_std):
    """The "mlp" JSON object from an nn.Sequential built by build_torch_mlp."""
    from torch import nn
    linears = [m for m in seq if isinstance(m, nn.Linear)]
    layers = []
    for i, lin in enumerate(linears):
        act = activation if i + 1 < len(linears) else "linear"
        w = lin.weight.detach().cpu().double().numpy()
        b = lin.bias.detach().cpu().double().numpy()
        layers.append({"in": int(lin.in_features), "out": int(lin.out_features),
                       "activation": act, "weight": w.tolist(), "bias": b.tolist()})
    return {
        "inputs": list(INPUT_NAMES),
        "input_mean": [float(v) for v in input_mean],
        "input_std": [float(v) for v in input_std],
        "output_mean": [float(v) for v in output_mean],
        "output_std": [float(v) for v in output_std],
        "layers": layers,
    }


def validate_mlp_dict(m):
    n_in = len(m["input_mean"])
    assert len(m["input_std"]) == n_in and len(m["inputs"]) == n_in
    assert all(v > 0 for v in m["input_std"]) and all(v > 0 for v in m["output_std"])
    prev = n_in
    for i, L in enumerate(m["layers"]):
        assert L["in"] == prev, "layer %d: in=%d, expected %d" % (i, L["in"], prev)
        assert L["activation"] in ACTIVATIONS
        assert len(L["weight"]) == L["out"] and all(len(r) == L["in"] for r in L["weight"])
        assert len(L["bias"]) == L["out"]
        prev = L["out"]
    assert m["layers"][-1]["activation"] == "linear"
    assert len(m["output_mean"]) == prev and len(m["output_std"]) == prev


def mlp_forward_numpy(m, X):
    """Evaluate the "mlp" object on X [N, 3] (float64) -> [N, 2], independently of torch."""
    X = np.atleast_2d(np.asarray(X, dtype=np.float64))
    a = (X - np.asarray(m["input_mean"])) / np.asarray(m["input_std"])
    for L in m["layers"]:
        W = np.asarray(L["weight"], dtype=np.float64)
        b = np.asarray(L["bias"], dtype=np.float64)
        a = a @ W.T + b
        if L["activation"] == "tanh":
            a = np.tanh(a)
        elif L["activation"] == "relu":
            a = np.maximum(a, 0.0)
    return a * np.asarray(m["output_std"]) + np.asarray(m["output_mean"])
