"""Mutation testing: does the suite fail when the code is wrong? (issue 13, section 3)

Usage (from the repository root)::

    python benchmarks/mutation.py                         # the default modules, then the report
    python benchmarks/mutation.py missionplanner/selection.py --tests tests/test_selection.py
    python benchmarks/mutation.py --protocol              # targeted set of ground_station/protocol/client.py
    python benchmarks/mutation.py --list missionplanner/grids.py   # print the mutants, run nothing
    python benchmarks/mutation.py --report-only           # rebuild MUTATION.md from stored results

A self-contained AST mutator. Each mutant changes one node of one module; the test files that
exercise that module (``TESTS`` below, or ``--tests``) run against it with ``-x``. A failing run
kills the mutant; a run exceeding ``--timeout-factor`` × the unmutated run's time is killed too
(reported apart as "timed out"); a passing run survives.

The working tree is never touched: the git-tracked and untracked-but-not-ignored files are copied
into one temporary directory per worker, the mutant is written there, and pytest runs from that
copy with ``PYTHONPATH`` pointing at it (so the editable install in ``.venv``, a meta-path finder
consulted after ``sys.path``, cannot shadow it; ``check_copy_is_used`` proves it with a broken
copy before any mutant runs).

Not mutated: string literals, docstrings and f-strings (mutating them rewards asserting exact
messages), type annotations, ``if TYPE_CHECKING`` blocks, ``assert`` statements (type narrowing),
``raise`` statements' arguments, decorators, and print/logging calls.

Equivalent mutants (no test can tell them apart from the original) are listed with a reason in
``benchmarks/mutation_equivalents.toml``, keyed by module, the stripped source line and the change;
they leave the score's denominator. Results per module are kept in
``benchmarks/results/mutation/*.json`` and merged into ``benchmarks/results/MUTATION.md``.
"""

from __future__ import annotations

import argparse
import ast
import concurrent.futures
import json
import os
import random
import re
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
from collections import Counter
from dataclasses import asdict, dataclass, replace
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results" / "mutation"
REPORT = REPO / "benchmarks" / "results" / "MUTATION.md"
EQUIVALENTS = REPO / "benchmarks" / "mutation_equivalents.toml"

# Per module, the test files that exercise it, most specific first so that -x stops early. A
# module's docstring examples run too (``--doctest-modules`` on the module itself).
TESTS: dict[str, list[str]] = {
    "missionplanner/objectives/energy.py": ["tests/test_energy.py", "tests/test_evaluation.py"],
    "missionplanner/grids.py": ["tests/test_grids.py"],
    "missionplanner/gridsearch.py": ["tests/test_gridsearch.py", "tests/test_seed_search.py"],
    "missionplanner/selection.py": ["tests/test_selection.py"],
    "missionplanner/mission/files.py": ["tests/test_mission_files.py", "tests/test_properties_files.py"],
    "missionplanner/mission/builder.py": ["tests/test_mission_builder.py"],
    "missionplanner/mission/reduce.py": ["tests/test_mission_builder.py"],
    "missionplanner/mission/rates.py": ["tests/test_mission_builder.py"],
    "missionplanner/mission/firmware.py": ["tests/test_mission_builder.py"],
    "missionplanner/mission/fence.py": ["tests/test_mission_builder.py"],
    "ground_station/protocol/client.py": ["tests/test_protocol.py"],
}
DEFAULT_MODULES = [m for m in TESTS if not m.startswith("ground_station/")]

# The targeted set of protocol/client.py: the retry, sequence, ACK and deadline logic (issue 13).
# Timeouts cost no wall time there: tests/test_protocol.py runs the exchanges on a VirtualClock, and its
# few real-transport tests use shortened timeouts (its UDP settings), so no extra fixture is needed.
PROTOCOL_FUNCTIONS = [
    "MissionClient._recv", "MissionClient.silence_limit", "MissionClient.deadline_for",
    "MissionClient._cancel", "MissionClient.upload", "MissionClient._settle_by_download",
    "MissionClient._upload_once", "MissionClient.download", "MissionClient._exchange",
]

_LOG_NAMES = {"log", "logger", "logging", "LOG", "_log", "warnings"}
_LOG_METHODS = {"debug", "info", "warning", "warn", "error", "exception", "critical"}

_CMP_SWAP: dict[type, type] = {ast.Lt: ast.LtE, ast.LtE: ast.Lt, ast.Gt: ast.GtE, ast.GtE: ast.Gt,
                               ast.Eq: ast.NotEq, ast.NotEq: ast.Eq, ast.Is: ast.IsNot,
                               ast.IsNot: ast.Is, ast.In: ast.NotIn, ast.NotIn: ast.In}
_BIN_SWAP: dict[type, type] = {ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div, ast.Div: ast.Mult,
                               ast.FloorDiv: ast.Div, ast.Mod: ast.FloorDiv, ast.Pow: ast.Mult,
                               ast.BitAnd: ast.BitOr, ast.BitOr: ast.BitAnd, ast.BitXor: ast.BitOr,
                               ast.LShift: ast.RShift, ast.RShift: ast.LShift}
# The spot check of issue 13, as whole-line changes (module, line as written, replacement line, which
# occurrence of the line). Lines that a rewrite has removed are reported as not found and skipped.
SPOT_CHECK: list[tuple[str, str, str, int]] = [
    ("missionplanner/selection.py", "return int(np.argmin(np.linalg.norm(N, axis=1)))",
     "return int(np.argmin(np.abs(N).max(axis=1)))", 0),
    ("missionplanner/objectives/energy.py", "+ s.climb_factor * np.asarray(climb, dtype=np.float64)",
     "+ s.descent_factor * np.asarray(climb, dtype=np.float64)", 0),
    ("missionplanner/objectives/energy.py", "+ s.descent_factor * np.asarray(descent, dtype=np.float64))",
     "+ s.climb_factor * np.asarray(descent, dtype=np.float64))", 0),
    ("missionplanner/grids.py", "layers[..., k] = ndimage.maximum_filter(layers[..., k - 1], size=3, mode=\"nearest\")",
     "layers[..., k] = ndimage.maximum_filter(layers[..., 0], size=3, mode=\"nearest\")", 0),
    # upload retries ×10 (first occurrence: upload; the second is download's)
    ("ground_station/protocol/client.py", "n_attempts = max(1, s.transfer_attempts)",
     "n_attempts = max(1, 10 * s.transfer_attempts)", 0),
    # a MISSION_ACK(ACCEPTED) before the last item has gone out is taken as success
    ("ground_station/protocol/client.py", "if not sent_last:", "if False:", 0),
]

OPERATORS = ("spot-check", "compare", "arith", "unary", "boolean", "not", "number", "bool-const", "return",
             "delete", "loop", "slice")


@dataclass(frozen=True)
class Mutant:
    """One change: ``source`` is the whole mutated module."""

    module: str
    line: int
    operator: str
    change: str
    line_text: str
    source: str

    @property
    def key(self) -> tuple[str, str, str]:
        return (self.module, self.line_text, self.change)


def _is_log_call(node: ast.AST) -> bool:
    if not isinstance(node, ast.Call):
        return False
    f = node.func
    if isinstance(f, ast.Name):
        return f.id == "print"
    if isinstance(f, ast.Attribute):
        if isinstance(f.value, ast.Name) and f.value.id in _LOG_NAMES:
            return True
        return f.attr in _LOG_METHODS and isinstance(f.value, ast.Name) and "log" in f.value.id.lower()
    return False


def _is_docstring(stmt: ast.stmt) -> bool:
    return (isinstance(stmt, ast.Expr) and isinstance(stmt.value, ast.Constant)
            and isinstance(stmt.value.value, str))


class _Collector(ast.NodeVisitor):
    """Walks a module and records (node, replacement node or statement text, operator, change)."""

    def __init__(self) -> None:
        self.found: list[tuple[ast.AST, str, str, str, bool]] = []   # node, new text, op, change, is_stmt

    def _expr(self, node: ast.expr, new: ast.expr, op: str) -> None:
        old, text = ast.unparse(node), ast.unparse(new)
        if old != text:
            self.found.append((node, f"({text})", op, f"{old} → {text}", False))

    def _stmt(self, node: ast.stmt, text: str, op: str) -> None:
        self.found.append((node, text, op, f"{ast.unparse(node)} → {text}", True))

    # --- skipped regions ------------------------------------------------------------------------
    def visit_JoinedStr(self, node: ast.JoinedStr) -> None:
        return

    def visit_Assert(self, node: ast.Assert) -> None:
        return

    def visit_Raise(self, node: ast.Raise) -> None:
        return

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
        return

    def visit_AnnAssign(self, node: ast.AnnAssign) -> None:
        if node.value is not None:
            self.visit(node.value)

    def visit_If(self, node: ast.If) -> None:
        test = node.test
        if (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or "__name__" in ast.unparse(test):
            return
        self.generic_visit(node)

    def _visit_function(self, node: ast.FunctionDef | ast.AsyncFunctionDef) -> None:
        # annotations and decorators are not visited; defaults and the body are
        for d in node.args.defaults + [d for d in node.args.kw_defaults if d is not None]:
            self.visit(d)
        self._body(node.body)

    visit_FunctionDef = visit_AsyncFunctionDef = _visit_function

    def visit_ClassDef(self, node: ast.ClassDef) -> None:
        self._body(node.body)

    def visit_Module(self, node: ast.Module) -> None:
        self._body(node.body)

    def _body(self, body: list[ast.stmt]) -> None:
        for i, stmt in enumerate(body):
            if i == 0 and _is_docstring(stmt):
                continue
            self.visit(stmt)

    # --- statements -----------------------------------------------------------------------------
    def visit_Expr(self, node: ast.Expr) -> None:
        if _is_log_call(node.value) or isinstance(node.value, ast.Constant):
            return
        if isinstance(node.value, ast.Call):
            self._stmt(node, "pass", "delete")
        self.generic_visit(node)

    def visit_AugAssign(self, node: ast.AugAssign) -> None:
        self._stmt(node, "pass", "delete")
        swap = _BIN_SWAP.get(type(node.op))
        if swap is not None:
            self.found.append((node, ast.unparse(ast.AugAssign(node.target, swap(), node.value)), "arith",
                               f"{ast.unparse(node)} → {ast.unparse(ast.AugAssign(node.target, swap(), node.value))}",
                               True))
        self.visit(node.value)

    def visit_Return(self, node: ast.Return) -> None:
        if node.value is not None and not (isinstance(node.value, ast.Constant) and node.value.value is None):
            self._stmt(node, "return None", "return")
            self.visit(node.value)

    def visit_Break(self, node: ast.Break) -> None:
        self._stmt(node, "continue", "loop")

    def visit_Continue(self, node: ast.Continue) -> None:
        self._stmt(node, "break", "loop")

    # --- expressions ----------------------------------------------------------------------------
    def visit_Call(self, node: ast.Call) -> None:
        if _is_log_call(node):
            return
        self.visit(node.func)
        for arg in node.args:
            self.visit(arg)
        for kw in node.keywords:
            # zip(..., strict=True) only adds an error for a length mismatch no caller produces
            if kw.arg != "strict":
                self.visit(kw.value)

    def visit_Compare(self, node: ast.Compare) -> None:
        for i, op in enumerate(node.ops):
            swap = _CMP_SWAP.get(type(op))
            if swap is not None:
                ops = list(node.ops)
                ops[i] = swap()
                self._expr(node, ast.Compare(node.left, ops, node.comparators), "compare")
        self.generic_visit(node)

    def visit_BinOp(self, node: ast.BinOp) -> None:
        swap = _BIN_SWAP.get(type(node.op))
        text_op = any(isinstance(s, ast.Constant) and isinstance(s.value, str) for s in (node.left, node.right))
        if swap is not None and not text_op:      # "a" + b builds a message; "a" - b only a TypeError
            self._expr(node, ast.BinOp(node.left, swap(), node.right), "arith")
        self.generic_visit(node)

    def visit_UnaryOp(self, node: ast.UnaryOp) -> None:
        if isinstance(node.op, (ast.USub, ast.Invert)):
            self._expr(node, node.operand, "unary")
        elif isinstance(node.op, ast.Not):
            self._expr(node, node.operand, "not")
        self.generic_visit(node)

    def visit_BoolOp(self, node: ast.BoolOp) -> None:
        other = ast.Or() if isinstance(node.op, ast.And) else ast.And()
        self._expr(node, ast.BoolOp(other, node.values), "boolean")
        self.generic_visit(node)

    def visit_Constant(self, node: ast.Constant) -> None:
        v = node.value
        if isinstance(v, bool):
            self._expr(node, ast.Constant(not v), "bool-const")
        elif isinstance(v, int):
            self._expr(node, ast.Constant({0: 1, 1: 0}.get(v, v + 1)), "number")
        elif isinstance(v, float):
            self._expr(node, ast.Constant(v * 2 if v else 1.0), "number")

    def visit_Slice(self, node: ast.Slice) -> None:
        # a non-constant bound one further (constant bounds are covered by "number")
        for name in ("lower", "upper"):
            bound = getattr(node, name)
            if bound is not None and not isinstance(bound, (ast.Constant, ast.UnaryOp)):
                self._expr(bound, ast.BinOp(bound, ast.Add(), ast.Constant(1)), "slice")
        self.generic_visit(node)


def _function_ranges(tree: ast.Module, names: list[str]) -> list[tuple[int, int]]:
    """Line ranges of the functions named ``Class.method`` or ``function``."""
    out: list[tuple[int, int]] = []
    found: set[str] = set()

    def walk(body: list[ast.stmt], prefix: str) -> None:
        for node in body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                qual = prefix + node.name
                if qual in names and not isinstance(node, ast.ClassDef):
                    found.add(qual)
                    out.append((node.lineno, node.end_lineno or node.lineno))
                walk(node.body, qual + ".")

    walk(tree.body, "")
    missing = sorted(set(names) - found)
    if missing:
        raise SystemExit(f"functions not found: {', '.join(missing)}")
    return out


def _replace(lines: list[bytes], node: ast.AST, text: str) -> str:
    """The module with ``node``'s span (byte offsets, as ast gives them) replaced by ``text``."""
    l0, c0 = node.lineno - 1, node.col_offset  # type: ignore[attr-defined]
    l1, c1 = node.end_lineno - 1, node.end_col_offset  # type: ignore[attr-defined]
    head, tail = lines[l0][:c0], lines[l1][c1:]
    new = lines[:l0] + [head + text.encode() + tail] + lines[l1 + 1:]
    return b"".join(new).decode()


def collect(module: str, *, functions: list[str] | None = None,
            operators: set[str] | None = None) -> list[Mutant]:
    """Every mutant of ``module`` (a path relative to the repository), in source order."""
    source = (REPO / module).read_text()
    tree = ast.parse(source)
    lines = source.encode().splitlines(keepends=True)
    text_lines = source.splitlines()
    ranges = _function_ranges(tree, functions) if functions else None
    c = _Collector()
    c.visit(tree)
    out: list[Mutant] = []
    cols: list[int] = []
    seen: set[str] = set()
    for node, text, op, change, _ in c.found:
        line = node.lineno  # type: ignore[attr-defined]
        if operators and op not in operators:
            continue
        if ranges and not any(a <= line <= b for a, b in ranges):
            continue
        mutated = _replace(lines, node, text)
        try:
            ast.parse(mutated)
        except SyntaxError:
            continue
        if mutated in seen or mutated == source:
            continue
        seen.add(mutated)
        out.append(Mutant(module, line, op, change, text_lines[line - 1].strip(), mutated))
        cols.append(node.col_offset)  # type: ignore[attr-defined]
    # the same change twice on one line (two 1s in "-1, n - 1"): the column tells them apart
    twice = Counter((m.line, m.change) for m in out)
    out = [replace(m, change=f"{m.change} (col {c})") if twice[(m.line, m.change)] > 1 else m
           for m, c in zip(out, cols, strict=True)]
    for mod, old, new, nth in SPOT_CHECK:
        if mod != module or (operators and "spot-check" not in operators):
            continue
        hits = [i for i, t in enumerate(text_lines) if t.strip() == old]
        if len(hits) <= nth:
            print(f"spot-check line not found in {module}: {old}", file=sys.stderr)
            continue
        i = hits[nth]
        if ranges and not any(a <= i + 1 <= b for a, b in ranges):
            continue
        indent = text_lines[i][: len(text_lines[i]) - len(text_lines[i].lstrip())]
        mutated = "\n".join(text_lines[:i] + [indent + new] + text_lines[i + 1:]) + "\n"
        out.append(Mutant(module, i + 1, "spot-check", f"{old} → {new}", old, mutated))
    return sorted(out, key=lambda m: m.line)


def load_equivalents() -> dict[tuple[str, str, str], str]:
    if not EQUIVALENTS.exists():
        return {}
    data = tomllib.loads(EQUIVALENTS.read_text())
    return {(e["module"], e["line"], e["change"]): e["reason"] for e in data.get("equivalent", [])}


# --- running ------------------------------------------------------------------------------------

def copy_repo(dest: Path) -> Path:
    """Copy the tracked files and the untracked, not ignored ones (the uncommitted state) to ``dest``."""
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=REPO, check=True,
                           capture_output=True).stdout.decode().split("\0")
    for rel in filter(None, files):
        src = REPO / rel
        if src.is_file():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / rel)
    return dest


def _env(copy: Path, extra: dict[str, str]) -> dict[str, str]:
    env = dict(os.environ)
    env.update(extra)
    env["PYTHONPATH"] = str(copy) + os.pathsep + env.get("PYTHONPATH", "")
    env["PYTHONDONTWRITEBYTECODE"] = "1"      # no .pyc: a mutant written in the same second as the last
    env["OPENBLAS_NUM_THREADS"] = env["OMP_NUM_THREADS"] = "1"   # forked children; 2 workers on 2 cores
    # the conftest finds the real OSM extracts next to the repository; the copy has no such neighbour
    env.setdefault("MISSIONPLANNER_SHARED_MAPS", str(REPO.parent / "shared" / "maps"))
    return env


# Third-party modules a worker imports once before it forks a child per mutant: on a loaded 2-core
# machine importing numpy, scipy and shapely costs more than most test files take to run. Nothing of
# this repository is imported before the fork, so every child imports the (mutated) copy afresh.
# Not pymavlink: it fixes the MAVLink version from MAVLINK20 at import, which tests/conftest.py sets.
PRELOAD = ("numpy", "scipy.ndimage", "scipy.spatial", "shapely", "pyproj", "pandas", "geopandas", "pymoo",
           "jsonschema", "hypothesis", "mcap", "pytest", "_pytest.doctest")


def serve(copy: str) -> None:
    """Worker loop (``--serve COPY``): one JSON request per stdin line, one JSON answer per line.

    A request is ``{"groups": [[pytest arguments], ...], "timeout": seconds or null}``; the answer
    ``{"status": "passed" | "failed" | "timeout", "seconds": s}``. Each group runs in a forked child
    in its own process group, killed whole at the timeout; the first group that fails ends the request.
    """
    import importlib

    sys.path[:] = [copy] + [p for p in sys.path if Path(p).resolve() != Path(__file__).resolve().parent]
    os.chdir(copy)
    for name in PRELOAD:
        try:
            importlib.import_module(name)
        except ImportError:
            pass
    assert not any(m.split(".")[0] in ("missionplanner", "ground_station") for m in sys.modules)
    for line in sys.stdin:
        req = json.loads(line)
        t0 = time.perf_counter()
        deadline = None if req["timeout"] is None else t0 + req["timeout"]
        status = "passed"
        for args in req["groups"]:             # one file at a time: a kill skips the later collections
            status = _run_child(args, deadline)
            if status != "passed":
                break
        print(json.dumps({"status": status, "seconds": time.perf_counter() - t0}), flush=True)


def _run_child(args: list[str], deadline: float | None) -> str:
    """Fork, run ``pytest.main(args)`` in the child, and wait for it until ``deadline``."""
    import signal

    pid = os.fork()
    if pid == 0:
        os.setpgid(0, 0)
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        import pytest
        try:
            code = int(pytest.main(args))
        except BaseException:  # noqa: BLE001 - any crash of the run is a failing run
            code = 3
        os._exit(code)
    while deadline is None or time.perf_counter() < deadline:
        done, code = os.waitpid(pid, os.WNOHANG)
        if done:
            # 5: nothing collected (a module without docstring examples), not a failure
            return "passed" if os.waitstatus_to_exitcode(code) in (0, 5) else "failed"
        time.sleep(0.05)
    os.killpg(pid, signal.SIGKILL)
    os.waitpid(pid, 0)
    return "timeout"


class Worker:
    """One `serve` process over one copy of the repository."""

    def __init__(self, copy: Path, env: dict[str, str]) -> None:
        self.copy = copy
        self.proc = subprocess.Popen([sys.executable, str(Path(__file__).resolve()), "--serve", str(copy)],
                                     cwd=copy, env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     text=True)

    def run(self, tests: list[str], module: str, timeout: float | None) -> tuple[str, float]:
        """``("passed" | "failed" | "timeout", seconds)`` of one pytest run in the copy."""
        common = ["-x", "-q", "-p", "no:cacheprovider", "--no-header"]
        groups = [common + ["--doctest-modules", module]] + [common + [t] for t in tests]
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.proc.stdin.write(json.dumps({"groups": groups, "timeout": timeout}) + "\n")
        self.proc.stdin.flush()
        answer = json.loads(self.proc.stdout.readline())
        return answer["status"], answer["seconds"]

    def close(self) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.close()
        self.proc.wait()


def check_copy_is_used(worker: Worker, module: str, tests: list[str]) -> None:
    """A copy whose module raises on import must fail the tests: else the tests read other code."""
    path = worker.copy / module
    good = path.read_text()
    path.write_text(good + "\nraise RuntimeError('deliberately broken copy')\n")
    try:
        probe = subprocess.run([sys.executable, "-c", f"import {module[:-3].replace('/', '.')}"],
                               cwd=worker.copy, env=_env(worker.copy, {}), capture_output=True)
        status, _ = worker.run(tests, module, None)
        if probe.returncode == 0 or b"deliberately broken" not in probe.stderr or status != "failed":
            raise SystemExit(f"the copy in {worker.copy} is not the code under test (the editable install wins)")
    finally:
        path.write_text(good)


def _plain_key(m: dict) -> tuple[str, str, str]:
    """A stored mutant's key without the column that tells twins on one line apart (older runs lack it)."""
    return (m["module"], m["line_text"], m["change"].split(" (col ")[0])


def result_path(module: str) -> Path:
    return RESULTS / (module.replace("/", "_")[:-3] + ".json")


def run_module(module: str, tests: list[str], *, workers: int, timeout_factor: float, sample: int | None,
               seed: int, functions: list[str] | None, operators: set[str] | None,
               extra_env: dict[str, str], rerun: bool = False) -> dict:
    mutants = collect(module, functions=functions, operators=operators)
    total_generated = len(mutants)
    previous = json.loads(result_path(module).read_text()) if rerun else None
    if previous is not None:
        # the survivors of the stored run, found again by their stable key (lines may have moved)
        keys = {_plain_key(m) for m in previous["mutants"] if m["outcome"] == "survived"}
        mutants = [m for m in mutants if _plain_key(asdict(m)) in keys]
        missing = keys - {_plain_key(asdict(m)) for m in mutants}
        if missing:
            print(f"{module}: {len(missing)} stored survivors no longer exist (code changed)")
    elif sample is not None and sample < len(mutants):
        # the spot check's mutants always run; the sample is drawn from the others
        spot = [m for m in mutants if m.operator == "spot-check"]
        rest = [m for m in mutants if m.operator != "spot-check"]
        mutants = sorted(spot + random.Random(seed).sample(rest, min(sample, len(rest))), key=lambda m: m.line)
    tests = [t for t in tests if (REPO / t).exists()]
    with tempfile.TemporaryDirectory(prefix="mutation-") as tmp:
        copies = [copy_repo(Path(tmp) / f"w{i}") for i in range(workers)]
        pool_ = [Worker(c, _env(c, extra_env)) for c in copies]
        check_copy_is_used(pool_[0], module, tests)
        status, baseline = pool_[0].run(tests, module, None)
        if status != "passed":
            raise SystemExit(f"{module}: the unmutated tests fail in the copy; fix that first")
        timeout = max(timeout_factor * baseline, 30.0)
        print(f"{module}: {len(mutants)} of {total_generated} mutants, baseline {baseline:.1f} s, "
              f"timeout {timeout:.0f} s, tests {' '.join(tests)}", flush=True)
        free = list(range(workers))
        results: list[dict] = []

        def one(m: Mutant) -> dict:
            w = free.pop()
            path = copies[w] / module
            original = path.read_text()
            try:
                path.write_text(m.source)
                status, secs = pool_[w].run(tests, module, timeout)
            finally:
                path.write_text(original)
                free.append(w)
            outcome = {"passed": "survived", "failed": "killed", "timeout": "timeout"}[status]
            print(f"  {outcome:8s} {secs:5.1f}s {module}:{m.line} [{m.operator}] {m.change[:90]}", flush=True)
            d = asdict(m)
            del d["source"]
            return d | {"outcome": outcome, "seconds": round(secs, 2)}

        t0 = time.perf_counter()
        with concurrent.futures.ThreadPoolExecutor(workers) as pool:
            results = list(pool.map(one, mutants))
        for worker in pool_:
            worker.close()
    if previous is not None:
        again = {_plain_key(r) for r in results}
        survivors = [m for m in previous["mutants"] if m["outcome"] == "survived"]
        for m in survivors:
            if _plain_key(m) not in again:
                m["outcome"] = "gone"        # the code it mutated was rewritten since
        kept = [m for m in previous["mutants"] if m["outcome"] != "survived"] + results
        kept.sort(key=lambda m: m["line"])
        previous.setdefault("first_survivors", len(survivors))
        previous["mutants"] = kept
        previous["rerun"] = (f"Survivors re-run {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} "
                             f"with {' '.join(tests)}")
        return previous
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True, text=True)
    return {"module": module, "tests": tests, "generated": total_generated, "run": len(mutants),
            "commit": head.stdout.strip() + " + uncommitted changes of the working tree",
            "sample_seed": seed if sample is not None else None, "functions": functions,
            "operators": sorted(operators) if operators else None, "baseline_s": round(baseline, 1),
            "timeout_s": round(timeout, 1), "wall_s": round(time.perf_counter() - t0, 1),
            "finished": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "mutants": results}


# --- report -------------------------------------------------------------------------------------

NOTES = {
    "ground_station/protocol/client.py": (
        "Targeted set: only mutants on the lines of the retry, sequence, ACK and deadline logic "
        f"({', '.join(f'`{f}`' for f in PROTOCOL_FUNCTIONS)}), run with the firmware-true client of "
        "issue 14; re-run it whenever that logic changes "
        "(`python benchmarks/mutation.py --protocol --sample 50`). "),
}


def _kept_from_report(text: str) -> tuple[dict[str, str], dict[str, str]]:
    """The table row and the section of every module in an earlier ``MUTATION.md``, by module path.

    The per-module results (``benchmarks/results/mutation/*.json``) of a run on another machine are not
    always at hand: a module that has none here keeps what the report last said of it, so that a run of
    one module does not drop the others from the report."""
    rows = {line.split("`")[1]: line for line in text.splitlines() if line.startswith("| `")}
    sections = {}
    for chunk in re.split(r"(?m)^(?=### `)", text)[1:]:
        sections[chunk.split("`")[1]] = "\n" + chunk.strip("\n")
    return rows, sections


def write_report() -> None:
    eq = load_equivalents()
    rows: dict[str, str] = {}
    sections: dict[str, str] = {}
    for path in sorted(RESULTS.glob("*.json")):
        details: list[str] = []
        r = json.loads(path.read_text())
        gone = sum(m["outcome"] == "gone" for m in r["mutants"])
        ms = [m for m in r["mutants"] if m["outcome"] != "gone"]
        killed = sum(m["outcome"] == "killed" for m in ms)
        timeout = sum(m["outcome"] == "timeout" for m in ms)
        surv = [m for m in ms if m["outcome"] == "survived"]
        equiv = [m for m in surv if (m["module"], m["line_text"], m["change"]) in eq]
        live = [m for m in surv if m not in equiv]
        denom = len(ms) - len(equiv)
        score = (killed + timeout) / denom if denom else 1.0
        scope = f"{len(r['mutants'])} of {r['generated']}" + (" (sample)" if r["sample_seed"] is not None else "")
        if r["functions"]:
            scope += " in " + ", ".join(f"`{f}`" for f in r["functions"])
        if gone:
            scope += f", {gone} gone since"
        rows[r["module"]] = (f"| `{r['module']}` | {scope} | {killed} | {timeout} | {len(live)} | {len(equiv)} "
                             f"| **{100 * score:.1f} %** | {r['wall_s'] / 60:.1f} min, {r['finished']} |")
        note = NOTES.get(r["module"], "")
        details.append(f"\n### `{r['module']}`\n\n{note}Tests: {', '.join(f'`{t}`' for t in r['tests'])} and the "
                       f"module's docstring examples; baseline {r['baseline_s']} s, mutant timeout "
                       f"{r['timeout_s']} s." + (f" {r['first_survivors']} survived the first run; {r['rerun']}." if r.get("rerun") else "") + "\n")
        details.append("Surviving mutants:\n" if live else "No surviving mutant.\n")
        details += [f"- `{m['module']}:{m['line']}` [{m['operator']}] `{m['change']}`"
                    + (f" in `{m['line_text']}`" if len(m["change"]) < 40 else "") for m in live]
        if equiv:
            details.append("\nEquivalent (left out of the denominator):\n")
            details += [f"- `{m['module']}:{m['line']}` [{m['operator']}] `{m['change']}`: "
                        f"{eq[(m['module'], m['line_text'], m['change'])]}" for m in equiv]
        sections[r["module"]] = "\n".join(details)
    if REPORT.exists():
        old_rows, old_sections = _kept_from_report(REPORT.read_text())
        for module in old_rows.keys() - rows.keys():
            rows[module] = old_rows[module]
            sections[module] = old_sections.get(module, "")
    REPORT.write_text(
        "# Mutation score\n\nGenerated by `python benchmarks/mutation.py` (see its `--help`). Score = "
        "killed / (mutants − equivalent); a mutant whose tests exceed the timeout (10 × the "
        "unmutated run's time, at least 30 s) counts as killed and is shown in its own column. "
        "Operators: comparison, arithmetic and bitwise swaps, unary minus/invert and `not` removal, "
        "`and`/`or`, numbers (0 ↔ 1, n → n + 1, x → 2x), True/False, return → None, removal of a bare "
        "call or augmented assignment, break/continue, slice bound + 1, and the issue's spot-check "
        "mutants (always run). Strings, docstrings, f-strings, annotations, asserts, raise arguments, "
        "decorators and print/logging calls are not mutated. Where \"mutants\" says *sample*, a seeded "
        "random sample (seed 13) of the generated mutants ran, to keep the whole run near an hour on "
        "2 cores; survivors were then re-run after the tests added for them (the note under each "
        "module says how many survived the first run).\n\n"
        "| module | mutants | killed | timed out (killed) | survived | equivalent | score | run |\n"
        "|---|---|---|---|---|---|---|---|\n" + "\n".join(rows[m] for m in sorted(rows)) + "\n"
        + "\n".join(sections[m] for m in sorted(sections)) + "\n")
    print(f"wrote {REPORT}")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("modules", nargs="*", help=f"module paths (default: {' '.join(DEFAULT_MODULES)})")
    p.add_argument("--tests", nargs="+", help="test files to run instead of the mapping in TESTS")
    p.add_argument("--protocol", action="store_true",
                   help="the targeted set of ground_station/protocol/client.py with short protocol timeouts")
    p.add_argument("--functions", nargs="+", help="mutate only these functions (Class.method)")
    p.add_argument("--operators", nargs="+", choices=OPERATORS, help="use only these operators")
    p.add_argument("--sample", type=int, help="run a seeded random sample of this many mutants per module")
    p.add_argument("--seed", type=int, default=13)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--timeout-factor", type=float, default=10.0)
    p.add_argument("--list", action="store_true", help="print the mutants and exit")
    p.add_argument("--report-only", action="store_true")
    p.add_argument("--rerun-survivors", action="store_true",
                   help="run only the stored run's survivors again (after new tests) and update it")
    p.add_argument("--serve", metavar="COPY", help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.serve:
        serve(a.serve)
        return 0
    if a.report_only:
        write_report()
        return 0
    modules = a.modules or (["ground_station/protocol/client.py"] if a.protocol else DEFAULT_MODULES)
    functions = a.functions or (PROTOCOL_FUNCTIONS if a.protocol else None)
    ops = set(a.operators) if a.operators else None
    for module in modules:
        if a.list:
            for m in collect(module, functions=functions, operators=ops):
                print(f"{module}:{m.line} [{m.operator}] {m.change}")
            continue
        if module not in TESTS and not a.tests:
            raise SystemExit(f"no test mapping for {module}: give --tests")
        r = run_module(module, a.tests or TESTS[module], workers=a.workers, timeout_factor=a.timeout_factor,
                       sample=a.sample, seed=a.seed, functions=functions, operators=ops,
                       extra_env={},
                       rerun=a.rerun_survivors)
        RESULTS.mkdir(parents=True, exist_ok=True)
        result_path(module).write_text(json.dumps(r, indent=1))
    if not a.list:
        write_report()
    return 0


if __name__ == "__main__":
    sys.exit(main())
