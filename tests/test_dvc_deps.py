"""Every DVC stage lists the project code its command imports, so a code change reruns the stages it
affects: a missing dep leaves stale outputs that `dvc repro` calls up to date.

A stage's imports are what a fresh interpreter holds after importing the command's entry module
without running its main (forked from one that preloaded only numpy and torch, for speed), plus the
imports written inside functions, since the CLIs import a subcommand's code only when it runs: those
are followed statically, keeping only the branch of an `if x == "<word>"` chain that the command's
own subcommand words select, and a CLI's `SUBCOMMANDS` (or `TASKS`) table is followed for its subcommand.
"""
from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Stage:
    name: str
    cmd: str
    deps: tuple[str, ...]


@dataclass(frozen=True)
class Entry:
    """`python -m module words...` or `python script words...`; words: the positional arguments
    before the first option (the subcommand and its selectors, e.g. `calibrate grasp`)."""
    module: str | None
    script: str | None
    words: tuple[str, ...]


def dvc_stages(root: Path = REPO) -> list[Stage]:
    """The stages as DVC resolves them (foreach / matrix items, `${...}` from params.yaml)."""
    from dvc.dependency.param import ParamsDependency
    from dvc.repo import Repo

    with Repo(str(root)) as repo:
        out = []
        for s in repo.index.stages:
            cmd = s.cmd if isinstance(s.cmd, str) else " && ".join(s.cmd)
            deps = tuple(d.def_path.rstrip("/") for d in s.deps if not isinstance(d, ParamsDependency))
            out.append(Stage(s.name, cmd, deps))
        return out


def entry_points(cmd: str) -> list[Entry]:
    """The Python entry points a stage command runs (none for a command that runs no Python)."""
    entries = []
    for part in cmd.replace("&&", ";").split(";"):
        argv = shlex.split(part)
        if not argv or Path(argv[0]).name not in ("python", "python3"):
            continue
        rest = argv[1:]
        if rest[:1] == ["-m"] and len(rest) > 1:
            module, script, args = rest[1], None, rest[2:]
        elif rest and rest[0].endswith(".py"):
            module, script, args = None, rest[0], rest[1:]
        else:
            raise ValueError(f"cannot tell which project code `{part.strip()}` runs")
        words = []
        for a in args:
            if a.startswith("-"):
                break
            words.append(a)
        entries.append(Entry(module, script, tuple(words)))
    return entries


# Runs in a fresh interpreter in the repo root: argv[1] the entries, argv[2] the selector words of
# every stage, argv[3] a folder. Each entry is probed in a child forked before any project code is
# imported, and writes the repo files of every module it imported to <folder>/<i>.json.
PROBE = r'''
import ast, importlib, importlib.util, json, os, sys, traceback
from pathlib import Path

root = Path.cwd().resolve()
entries, selectors, out = json.loads(sys.argv[1]), set(json.loads(sys.argv[2])), Path(sys.argv[3])
words = set()

def repo_file(mod):
    f = getattr(mod, "__file__", None)
    if not f or not Path(f).is_absolute():     # some extension modules name a bare file
        return None
    p = Path(f).resolve()
    if root not in p.parents or ".venv" in p.parts or "site-packages" in p.parts:
        return None
    return p

def in_repo(name):
    try:
        spec = importlib.util.find_spec(name.partition(".")[0])
    except (ImportError, ValueError):
        return False
    locs = list(spec.submodule_search_locations or []) + [spec.origin or ""] if spec else []
    return any(l and root in Path(l).resolve().parents for l in locs)

def selector(test):
    """(x, 'lit') for a test `x == 'lit'` (either side), else None."""
    if isinstance(test, ast.Compare) and len(test.ops) == 1 and isinstance(test.ops[0], ast.Eq):
        for side, other in ((test.comparators[0], test.left), (test.left, test.comparators[0])):
            if isinstance(side, ast.Constant) and isinstance(side.value, str):
                return ast.dump(other), side.value
    return None

def chain(node):
    """An if / elif chain on one expression: [(literal, body)], the rest (else, or a later if)."""
    key, arms = None, []
    while isinstance(node, ast.If) and selector(node.test) and (key is None or selector(node.test)[0] == key):
        key, lit = selector(node.test)
        arms.append((lit, node.body))
        node = node.orelse
        if len(node) == 1 and isinstance(node[0], ast.If):
            node = node[0]
        else:
            break
    rest = node if isinstance(node, list) else [node]
    return arms, rest

def blocks(node):
    """The statement lists inside a statement (bodies, else, handlers, match cases)."""
    for _, value in ast.iter_fields(node):
        if isinstance(value, list) and value and isinstance(value[0], ast.stmt):
            yield value
        elif isinstance(value, list):
            yield from (v.body for v in value if isinstance(v, (ast.excepthandler, ast.match_case)))

def imports(stmts):
    """The import statements of a block that this command may run."""
    for node in stmts:
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            yield from imports(node.orelse)
            continue
        arms, rest = chain(node) if isinstance(node, ast.If) else ([], [])
        if arms:
            taken = [body for lit, body in arms if lit in words]
            if taken:                           # the branch this command selects
                yield from imports(taken[0])
                if isinstance(taken[0][-1], (ast.Return, ast.Raise)):
                    return                      # what follows is another command's code
                continue
            for lit, body in arms:              # another command's branch: skipped
                if lit not in selectors:
                    yield from imports(body)
            yield from imports(rest)
            continue
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        for block in blocks(node):
            yield from imports(block)

def names(node, package):
    """The module names an import statement may load (`from a import b`: a, and a.b if a module)."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    base = importlib.util.resolve_name("." * node.level + (node.module or ""), package) if node.level \
        else node.module
    return [base] + [f"{base}.{a.name}" for a in node.names if a.name != "*"]

def load(name):
    if not in_repo(name):
        return None
    if name in sys.modules:
        return sys.modules[name]
    try:
        if importlib.util.find_spec(name) is None:
            return None
    except ModuleNotFoundError:                 # `from pkg import attr`: an attribute, not a module
        return None
    return importlib.import_module(name)

def probe(entry):
    """The repo files imported for `entry`: its entry module, then what it imports inside functions."""
    if entry["module"]:
        spec = importlib.util.find_spec(entry["module"])
        main = importlib.import_module(entry["module"] + ".__main__" if spec.submodule_search_locations
                                       else entry["module"])
    else:
        spec = importlib.util.spec_from_file_location("__dvc_entry__", entry["script"])
        main = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = main
        spec.loader.exec_module(main)
    todo = {n for n, m in list(sys.modules.items()) if repo_file(m)}
    table = getattr(main, "SUBCOMMANDS", getattr(main, "TASKS", None))   # a CLI that hands a subcommand to its module
    if isinstance(table, dict) and entry["words"] and entry["words"][0] in table:
        load(table[entry["words"][0]])
        todo = {n for n, m in list(sys.modules.items()) if repo_file(m)} - {main.__name__}
    done = set()
    while todo:
        name = todo.pop()
        done.add(name)
        mod = sys.modules[name]
        before = set(sys.modules)
        tree = ast.parse(repo_file(mod).read_text())
        for node in imports(tree.body):
            for n in names(node, mod.__package__ or ""):
                if n not in done and repo_file(load(n)):
                    todo.add(n)
        todo |= {n for n in set(sys.modules) - before if repo_file(sys.modules[n])} - done
    return sorted({str(repo_file(m).relative_to(root)) for m in list(sys.modules.values()) if repo_file(m)})

for name in ("numpy", "torch"):                 # slow third-party imports most entries share: once
    try:
        importlib.import_module(name)
    except ImportError:
        pass
assert not any(repo_file(m) for m in list(sys.modules.values())), "project code imported before the fork"
running, failed = {}, []

def reap():
    pid, status = os.wait()
    if status:
        failed.append(entries[running[pid]])
    del running[pid]

for i, entry in enumerate(entries):
    if len(running) == 2:                       # two at a time: the machine has two cores
        reap()
    pid = os.fork()
    if pid == 0:
        code = 1
        try:
            words = set(entry["words"])
            (out / f"{i}.json").write_text(json.dumps(probe(entry)))
            code = 0
        except BaseException:
            print(f"probing {entry}:", file=sys.stderr)
            traceback.print_exc()
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(code)
    running[pid] = i
while running:
    reap()
if failed:
    sys.exit(f"could not probe {failed}")
'''

def probe(entries: list[Entry], selectors: frozenset[str], root: Path = REPO) -> list[frozenset[str]]:
    """The repo files (relative paths) that importing each entry loads, in a fresh process each."""
    env = {**os.environ, "PYTHONPATH": str(root), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    with tempfile.TemporaryDirectory() as out:
        p = subprocess.run([sys.executable, "-c", PROBE, json.dumps([e.__dict__ for e in entries]),
                            json.dumps(sorted(selectors)), out], cwd=root, env=env, capture_output=True,
                           text=True, timeout=300)
        assert p.returncode == 0, f"importing the entry points failed:\n{p.stderr[-5000:]}"
        return [frozenset(json.loads((Path(out) / f"{i}.json").read_text())) for i in range(len(entries))]


class Imports:
    """Imported files per stage; one probe per distinct entry point."""

    def __init__(self, stages: list[Stage], root: Path = REPO):
        entries = sorted({e for s in stages for e in entry_points(s.cmd)}, key=repr)
        self.selectors = frozenset(w for e in entries for w in e.words)
        self.by_entry = dict(zip(entries, probe(entries, self.selectors, root)))

    def __call__(self, stage: Stage) -> frozenset[str]:
        return frozenset().union(*(self.by_entry[e] for e in entry_points(stage.cmd)))


def covered(path: str, deps: tuple[str, ...]) -> bool:
    return any(path == d or path.startswith(d + "/") for d in deps)


def missing_deps(stages: list[Stage], imported) -> dict[str, list[str]]:
    """{stage: imported repo files no dep of the stage covers}, for the stages missing any."""
    missing = {}
    for s in stages:
        deps = tuple(os.path.normpath(d) for d in s.deps)
        files = sorted(f for f in imported(s) if not covered(f, deps))
        if files:
            missing[s.name] = files
    return missing


@pytest.fixture(scope="module")
def stages() -> list[Stage]:
    return dvc_stages()


@pytest.fixture(scope="module")
def imported(stages) -> Imports:
    return Imports(stages)


def test_every_stage_depends_on_the_code_it_imports(stages, imported):
    missing = missing_deps(stages, imported)
    assert not missing, "stages whose deps miss code their command imports:\n" + "\n".join(
        f"  {name}: {', '.join(files)}" for name, files in missing.items())


def test_a_dropped_dep_is_reported(stages, imported):
    """Without `models`, an evaluate stage is reported with exactly the model files it imports."""
    victim = next(s for s in stages if s.name.startswith("evaluate@"))
    models = sorted(f for f in imported(victim) if f.startswith("models/"))
    assert "models/hub.py" in models and "models/__init__.py" in models
    cut = [replace(s, deps=tuple(d for d in s.deps if d != "models")) if s is victim else s for s in stages]
    assert cut != stages
    before, after = missing_deps(stages, imported), missing_deps(cut, imported)
    assert after.pop(victim.name) == sorted(set(before.get(victim.name, [])) | set(models))
    assert after == {k: v for k, v in before.items() if k != victim.name}


def test_subcommand_code_is_found_and_other_subcommands_are_not(stages, imported):
    """The lazy, per-subcommand imports are followed for the subcommand the command runs only."""
    by_name = {s.name: imported(s) for s in stages}
    grasp = next(v for k, v in by_name.items() if k.startswith("evaluate@") and k.endswith("-grasp"))
    assert "eval/grasp/task.py" in grasp and not any(f.startswith("eval/refer/") for f in grasp)
    assert "pipeline/ingest.py" in by_name["ingest"] and "pipeline/decode.py" not in by_name["ingest"]
    assert "eval/control/bc.py" in by_name[next(k for k in by_name if k.startswith("control"))]
    assert "eval/featurizer.py" not in by_name["report"]
