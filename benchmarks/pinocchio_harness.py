"""Pinocchio's ``aba`` on the array's tree, timed by a C++ program (the bench's reference speed).

The tree is the one of :mod:`solardeploy.validation.pinocchio_tree` (free flyer at the bus CoM,
one ``JointModelRevoluteUnaligned`` per hinge at H_k, every wing a branch), read by the C++
program from a file of the configuration's numbers (one build for every configuration).
Pinocchio is used header-only, so ``aba`` is compiled with exactly the flags given (the bench
passes the ones its own C harness uses). Headers: the ``pin`` wheel's cmeel prefix, and Eigen
from ``cmeel-eigen`` (both in the test extra).
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import tempfile
import threading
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


def _row(v) -> str:
    return " ".join(repr(float(x)) for x in np.ravel(v))


#: the C++ timing program: it reads the tree and the state from the file argv[2] (so one build
#: serves every configuration: the model is Pinocchio's run-time data, not compiled constants) and
#: times ``aba(model, data, q, v, tau)`` argv[1] times; prints ns per call
HARNESS_SOURCE = r"""#include <pinocchio/multibody.hpp>
#include <pinocchio/spatial.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <vector>
using namespace pinocchio;
static Eigen::Matrix3d matrix3(std::ifstream &in) {
  Eigen::Matrix3d m;
  for (int i = 0; i < 3; ++i) for (int j = 0; j < 3; ++j) in >> m(i, j);
  return m;
}
static Eigen::Vector3d vector3(std::ifstream &in) { Eigen::Vector3d v; in >> v[0] >> v[1] >> v[2]; return v; }
int main(int argc, char **argv) {
  if (argc != 3) { std::fprintf(stderr, "usage: aba CALLS TREE_FILE\n"); return 2; }
  long n = atol(argv[1]);
  std::ifstream in(argv[2]);
  Model model;
  model.gravity.setZero();
  double bus_mass; in >> bus_mass;
  Eigen::Matrix3d Ib = matrix3(in);
  JointIndex bus = model.addJoint(0, JointModelFreeFlyer(), SE3::Identity(), "bus");
  model.appendBodyToJoint(bus, Inertia(bus_mass, Eigen::Vector3d::Zero(), Ib), SE3::Identity());
  long joints; in >> joints;
  std::vector<JointIndex> joint(joints);
  for (long i = 0; i < joints; ++i) {
    long parent; in >> parent;
    Eigen::Vector3d axis = vector3(in), point = vector3(in), com = vector3(in);
    double mass; in >> mass;
    Eigen::Matrix3d I = matrix3(in);
    joint[i] = model.addJoint(parent < 0 ? bus : joint[parent], JointModelRevoluteUnaligned(axis),
                              SE3(Eigen::Matrix3d::Identity(), point), "j" + std::to_string(i));
    model.appendBodyToJoint(joint[i], Inertia(mass, com, I), SE3::Identity());
  }
  Data data(model);
  Eigen::VectorXd q(model.nq), v(model.nv), tau(model.nv);
  for (int i = 0; i < model.nq; ++i) in >> q[i];
  for (int i = 0; i < model.nv; ++i) in >> v[i];
  for (int i = 0; i < model.nv; ++i) in >> tau[i];
  if (!in) { std::fprintf(stderr, "aba: %s is short of numbers\n", argv[2]); return 2; }
  double acc = 0.0;
  for (long i = 0; i < 1000; ++i) aba(model, data, q, v, tau);
  auto t0 = std::chrono::steady_clock::now();
  for (long i = 0; i < n; ++i) { q[7] += 1e-12; aba(model, data, q, v, tau); acc += data.ddq[0]; }
  auto t1 = std::chrono::steady_clock::now();
  std::printf("%.4f %g\n", std::chrono::duration<double, std::nano>(t1 - t0).count() / n, acc);
  return 0;
}
"""


def tree_file_text(cfg: Config, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> str:
    """The harness's input: the bus, the tree of :func:`~solardeploy.modeling.array_tree.array_tree`
    (every wing a branch on the bus; with flexible panels their joints too), then q, v and tau."""
    tree = array_tree(cfg)
    lines = [f"{float(cfg.bus.mass)!r} {_row(cfg.bus.inertia)}", str(len(tree))]
    for joint in tree:
        lines.append(f"{joint.parent} {_row(joint.axis)} {_row(joint.offset)} {_row(joint.com)} "
                     f"{float(joint.mass)!r} {_row(joint.inertia)}")
    lines += [_row(q), _row(v), _row(tau)]
    return "\n".join(lines) + "\n"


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
    exe = harness(flags)
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "tree.txt"
        tree.write_text(tree_file_text(cfg, q, v, tau))
        runs = [float(subprocess.run([str(exe), str(calls), str(tree)], check=True, capture_output=True,
                                     text=True).stdout.split()[0]) for _ in range(repeats)]
    return min(runs)


_BUILDING = threading.Lock()  # one build at a time: a second caller waits for the first's


def harness(flags: Sequence[str]) -> Path:
    """The compiled harness (one for every configuration), cached (about a minute of g++ and 2.6 GB
    the first time) in ``$SOLARDEPLOY_CACHE/bench`` under the digest of its source, flags, include
    folders and host, and checked against its recorded SHA-256 before it is run; safe to call from
    threads (the bench builds it in the background while its first sections run)."""
    with _BUILDING:
        return _built_harness(flags)


def _built_harness(flags: Sequence[str]) -> Path:
    source = HARNESS_SOURCE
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
