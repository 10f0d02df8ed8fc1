"""Pinocchio's ``aba`` on the array's tree, timed by a C++ program (the bench's reference speed).

The tree is the one of :mod:`solardeploy.validation.pinocchio_tree` (free flyer at the bus CoM,
one ``JointModelRevoluteUnaligned`` per hinge at H_k, every wing a branch), written out as C++ with
the configuration's numbers. Pinocchio is used header-only, so ``aba`` is compiled with exactly
the flags given (the bench passes the ones its own C harness uses). Headers: the ``pin`` wheel's
cmeel prefix, and Eigen from ``cmeel-eigen`` (both in the test extra).
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from solardeploy.modeling.array_tree import array_tree
from solardeploy.modeling.cache import writable_cache_dir
from solardeploy.modeling.config import Config
from solardeploy.runtime.native.compiler import host_signature
from solardeploy.runtime.native.library_cache import verified, write_atomic

#: Pinocchio's own compile definitions (its CMake config): its joint variant needs the larger MPL limits
_DEFINES = ("-DNDEBUG", "-DBOOST_MPL_LIMIT_LIST_SIZE=30", "-DBOOST_MPL_LIMIT_VECTOR_SIZE=30",
            "-DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", "-DBOOST_FUSION_INVOKE_MAX_ARITY=12")


def _vec(v) -> str:
    return ", ".join(repr(float(x)) for x in np.ravel(v))


def harness_source(cfg: Config, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> str:
    """C++ timing ``aba(model, data, q, v, tau)`` ``argv[1]`` times; prints ns per call. The tree
    is :func:`~solardeploy.modeling.array_tree.array_tree`'s (every wing a branch on the bus)."""
    body = []
    tree = array_tree(cfg)  # with flexible panels their joints too (joint[i]: the i-th in tree order)
    for i, joint in enumerate(tree):
        parent = "bus" if joint.parent < 0 else f"joint[{joint.parent}]"
        body.append(f"""  {{
    Eigen::Matrix3d I; I << {_vec(joint.inertia)};
    Eigen::Vector3d axis({_vec(joint.axis)}), point({_vec(joint.offset)}), com({_vec(joint.com)});
    joint[{i}] = model.addJoint({parent}, JointModelRevoluteUnaligned(axis),
                                  SE3(Eigen::Matrix3d::Identity(), point), "j{i}");
    model.appendBodyToJoint(joint[{i}], Inertia({joint.mass!r}, com, I), SE3::Identity());
  }}""")
    return f"""#include <pinocchio/multibody.hpp>
#include <pinocchio/spatial.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <chrono>
#include <cstdio>
#include <cstdlib>
using namespace pinocchio;
int main(int argc, char **argv) {{
  long n = argc > 1 ? atol(argv[1]) : 100000L;
  Model model;
  model.gravity.setZero();
  Eigen::Matrix3d Ib; Ib << {_vec(cfg.bus.inertia)};
  JointIndex bus = model.addJoint(0, JointModelFreeFlyer(), SE3::Identity(), "bus");
  model.appendBodyToJoint(bus, Inertia({cfg.bus.mass!r}, Eigen::Vector3d::Zero(), Ib), SE3::Identity());
  JointIndex joint[{len(tree)}];
{chr(10).join(body)}
  Data data(model);
  Eigen::VectorXd q(model.nq), v(model.nv), tau(model.nv);
  q << {_vec(q)};
  v << {_vec(v)};
  tau << {_vec(tau)};
  double acc = 0.0;
  for (long i = 0; i < 1000; ++i) aba(model, data, q, v, tau);
  auto t0 = std::chrono::steady_clock::now();
  for (long i = 0; i < n; ++i) {{ q[7] += 1e-12; aba(model, data, q, v, tau); acc += data.ddq[0]; }}
  auto t1 = std::chrono::steady_clock::now();
  std::printf("%.4f %g\\n", std::chrono::duration<double, std::nano>(t1 - t0).count() / n, acc);
  return 0;
}}
"""


def cmeel_include_dirs() -> list[Path]:
    """Pinocchio's and Eigen's headers in the installed wheels (cmeel prefix)."""
    import cmeel  # the pin wheel's packaging helper, with the prefix its headers live in

    prefix = Path(cmeel.__file__).resolve().parent.parent / "cmeel.prefix"
    candidates = [prefix / "include", prefix / "include" / "eigen3"]
    missing = [str(d) for d, probe in ((candidates[0], "pinocchio/algorithm/aba.hpp"),
                                       (candidates[1], "Eigen/Core")) if not (d / probe).is_file()]
    if missing:
        raise RuntimeError(f"Pinocchio or Eigen headers not found under {missing}: install them "
                           "(pip install pin cmeel-eigen, or the checkout's test extra: pip install '.[test]')")
    return candidates


def time_pinocchio_aba(cfg: Config, q: np.ndarray, v: np.ndarray, tau: np.ndarray, calls: int,
                       flags: Sequence[str], repeats: int = 3) -> float:
    """ns per ``aba`` call (best of ``repeats`` runs), compiled with ``flags``."""
    exe = _harness(harness_source(cfg, q, v, tau), flags)
    runs = [float(subprocess.run([str(exe), str(calls)], check=True, capture_output=True,
                                 text=True).stdout.split()[0]) for _ in range(repeats)]
    return min(runs)


def _harness(source: str, flags: Sequence[str]) -> Path:
    """The compiled harness of ``source``, cached (about a minute of g++ and 2.6 GB the first
    time) in ``$SOLARDEPLOY_CACHE/bench`` under the digest of its source, flags, include folders
    and host, and checked against its recorded SHA-256 before it is run."""
    includes = [f"-I{p}" for p in cmeel_include_dirs()]
    key = hashlib.sha256("\0".join([source, *flags, *_DEFINES, *includes, host_signature()]).encode())
    folder = writable_cache_dir("the Pinocchio harness of the bench is built there") / "bench" / \
        f"pinocchio-aba-{key.hexdigest()[:20]}"
    exe, record = folder / "aba", folder / "aba.sha256"
    if verified(exe, record):
        return exe
    folder.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"aba.{os.getpid()}.", dir=folder) as tmp:
        src, built = Path(tmp) / "aba.cpp", Path(tmp) / "aba"
        src.write_text(source)
        cmd = ["g++", "-std=c++17", *flags, *_DEFINES, *includes, str(src), "-o", str(built)]
        print("bench: compiling the Pinocchio aba harness (about a minute, cached after) ...", file=sys.stderr,
              flush=True)
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stderr[-3000:]}")
        built.replace(exe)
    write_atomic(record, (hashlib.sha256(exe.read_bytes()).hexdigest() + "\n").encode())
    return exe
