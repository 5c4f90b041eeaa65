"""Build hook: puts the protocol (../proto/panda.proto, the one source of truth) into the package,
so that `pip install ./robot/bridge` works on the robot PC without the rest of the repo.
Everything else is in pyproject.toml."""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py
from setuptools.command.sdist import sdist

HERE = Path(__file__).resolve().parent


def proto_source() -> Path:
    for p in (HERE / "beed_panda_bridge" / "panda.proto", HERE.parent / "proto" / "panda.proto"):
        if p.is_file():
            return p
    raise FileNotFoundError(
        "panda.proto not found next to the package nor at ../proto/panda.proto: build from a "
        "checkout of the beed repository (pip install ./robot/bridge)"
    )


class BuildPyWithProto(build_py):
    def run(self):
        super().run()
        dest = Path(self.build_lib) / "beed_panda_bridge" / "panda.proto"
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(proto_source(), dest)


class SdistWithProto(sdist):
    def make_release_tree(self, base_dir, files):
        super().make_release_tree(base_dir, files)
        shutil.copyfile(proto_source(), Path(base_dir) / "beed_panda_bridge" / "panda.proto")


setup(cmdclass={"build_py": BuildPyWithProto, "sdist": SdistWithProto})
