"""The generated Python stubs of `panda.proto`, made at import time with grpcio-tools.

Nothing generated is checked in: `load()` runs grpcio-tools' protoc (in-process, ~0.1 s) on the
proto into a temporary folder, imports `panda_pb2` and `panda_pb2_grpc` from there and removes
the folder. The proto is looked up, in order:

1. `$BEED_PANDA_PROTO`, when set;
2. `panda.proto` next to this file (an installed package: the build copies it in);
3. `../../proto/panda.proto` from this file (the source tree: `robot/proto/panda.proto`).
"""

from __future__ import annotations

import importlib.util
import os
import sys
import tempfile
import threading
from pathlib import Path
from types import ModuleType
from typing import Optional, Tuple

_lock = threading.Lock()
_loaded: Optional[Tuple[ModuleType, ModuleType]] = None


def find_proto() -> Path:
    here = Path(__file__).resolve().parent
    env = os.environ.get("BEED_PANDA_PROTO")
    candidates = ([Path(env)] if env else []) + [
        here / "panda.proto",
        here.parent.parent / "proto" / "panda.proto",
    ]
    for c in candidates:
        if c.is_file():
            return c
    raise FileNotFoundError(
        "panda.proto not found; looked at: "
        + ", ".join(str(c) for c in candidates)
        + " (set BEED_PANDA_PROTO to its path)"
    )


def _import_from(path: Path, name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise
    return module


def load() -> Tuple[ModuleType, ModuleType]:
    """(panda_pb2, panda_pb2_grpc), generated once per process."""
    global _loaded
    with _lock:
        if _loaded is not None:
            return _loaded
        try:
            from grpc_tools import protoc  # noqa: PLC0415
        except ImportError as e:
            raise RuntimeError("grpcio-tools is needed to generate the stubs: pip install grpcio-tools") from e
        proto = find_proto()
        # The well-known types (google/protobuf/*.proto) ship inside grpc_tools.
        wkt = Path(protoc.__file__).resolve().parent / "_proto"
        with tempfile.TemporaryDirectory(prefix="beed-panda-stubs-") as out:
            args = [
                "grpc_tools.protoc",
                f"-I{proto.parent}",
                f"-I{wkt}",
                f"--python_out={out}",
                f"--grpc_python_out={out}",
                str(proto),
            ]
            rc = protoc.main(args)
            if rc != 0:
                raise RuntimeError(f"protoc failed on {proto} (exit {rc}); see its message above")
            stem = proto.stem
            pb2 = _import_from(Path(out) / f"{stem}_pb2.py", f"{stem}_pb2")
            pb2_grpc = _import_from(Path(out) / f"{stem}_pb2_grpc.py", f"{stem}_pb2_grpc")
        _loaded = (pb2, pb2_grpc)
        return _loaded
