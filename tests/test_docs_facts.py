"""What the README and docs/ quote agrees with the code, params.yaml and the committed results.

- Every interval quoted as `mean [low, high]` is a committed result (a `{mean, ci95}` in a results or
  run metrics file), to the digits quoted.
- Every count of steps or epochs is a value that params.yaml, a training recipe, an evaluation
  profile or a config dataclass of the code sets (a drifted "1,000 steps" where the code says 800
  fails here).
- The statements that name one setting say what that setting is (`FACTS`).
"""
from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", ROOT / "ARCHITECTURE.md", *sorted((ROOT / "docs").glob("*.md"))]
NUMBER = r"[+\-−]?\d+(?:\.\d+)?"
INTERVAL = re.compile(rf"({NUMBER})( ?%)? \[({NUMBER})(?: ?%)?, ({NUMBER})(?: ?%)?\]")
COUNT = re.compile(r"\b(\d[\d,]*)(k?) (?:training |optimiser )?(steps|epochs)\b")


def number(text: str) -> float:
    return float(text.replace("−", "-").replace("+", ""))


def decimals(text: str) -> int:
    return len(text.split(".")[1]) if "." in text else 0


def committed_intervals() -> list[tuple[float, float, float]]:
    found = []

    def walk(node):
        if isinstance(node, dict):
            ci = node.get("ci95")
            if isinstance(node.get("mean"), (int, float)) and isinstance(ci, list) and len(ci) == 2 \
                    and all(isinstance(v, (int, float)) for v in ci):
                found.append((node["mean"], *ci))
            for v in node.values():
                walk(v)
        elif isinstance(node, list):
            for v in node:
                walk(v)

    for path in [*ROOT.glob("results/**/*.json"), *ROOT.glob("runs/*/metrics.json")]:
        if path.name in ("metrics.json", "report.json", "claims.json", "details.json") and "eval-cache" not in path.parts:
            walk(json.loads(path.read_text()))
    for path in ROOT.glob("results/**/report.md"):          # the reports' tables, made from the same files
        found += [(number(m.group(1)), number(m.group(3)), number(m.group(4))) for m in INTERVAL.finditer(path.read_text())]
    return found


def quoted_intervals():
    for page in PAGES:
        for line_no, line in enumerate(page.read_text().splitlines(), 1):
            for m in INTERVAL.finditer(line):
                yield page.relative_to(ROOT), line_no, m


def test_every_quoted_interval_is_a_committed_result():
    known = committed_intervals()
    assert len(known) > 100
    missing = []
    for page, line_no, m in quoted_intervals():
        quoted = [m.group(1), m.group(3), m.group(4)]
        scale = 100 if m.group(2) else 1
        tol = max(0.6 * 10 ** -decimals(q) for q in quoted)
        want = [number(q) / scale for q in quoted]
        if not any(all(abs(k - w) <= tol / scale for k, w in zip(found, want))
                   for found in known):
            missing.append(f"{page}:{line_no}: {m.group(0)}")
    assert not missing, "intervals quoted that no committed result holds:\n" + "\n".join(missing)


def _numbers_under(node, keys: re.Pattern) -> set[int]:
    out = set()
    if isinstance(node, dict):
        for k, v in node.items():
            if keys.search(str(k)) and isinstance(v, int) and not isinstance(v, bool):
                out.add(v)
            out |= _numbers_under(v, keys)
    elif isinstance(node, list):
        for v in node:
            out |= _numbers_under(v, keys)
    return out


def configured(unit: str) -> set[int]:
    """Every value a setting named like `unit` takes in params.yaml, the recipes, the profiles and the
    code's config dataclasses and argument defaults."""
    keys = re.compile({"steps": r"step|eval_every|horizon", "epochs": r"epoch"}[unit])
    values: set[int] = set()
    for path in [ROOT / "params.yaml", *ROOT.glob("train/configs/**/*.yaml"), *ROOT.glob("eval/profiles/*.yaml"),
                 *ROOT.glob("experiments/**/params.yaml")]:
        values |= _numbers_under(yaml.safe_load(path.read_text()), keys)
    field = re.compile(rf"(\w*(?:{keys.pattern})\w*)\s*:\s*int(?: \| None)?\s*=\s*([\d_]+)")
    for path in [*ROOT.glob("eval/**/*.py"), *ROOT.glob("train/*.py"), *ROOT.glob("pipeline/*.py")]:
        values |= {int(v.replace("_", "")) for _, v in field.findall(path.read_text())}
    return values


@pytest.mark.parametrize("unit", ["steps", "epochs"])
def test_every_step_and_epoch_count_quoted_is_a_configured_value(unit):
    allowed = configured(unit)
    wrong = []
    for page in PAGES:
        for line_no, line in enumerate(page.read_text().splitlines(), 1):
            for m in COUNT.finditer(line):
                if m.group(3) != unit:
                    continue
                n = int(m.group(1).replace(",", "")) * (1000 if m.group(2) else 1)
                if n not in allowed:
                    wrong.append(f"{page.relative_to(ROOT)}:{line_no}: {m.group(0)!r}")
    assert not wrong, f"{unit} quoted that no setting has ({sorted(allowed)}):\n" + "\n".join(wrong)


def _params() -> dict:
    return yaml.safe_load((ROOT / "params.yaml").read_text())


def _profile(name: str) -> dict:
    return yaml.safe_load((ROOT / "eval" / "profiles" / f"{name}.yaml").read_text())


def _recipe(path: str) -> dict:
    return yaml.safe_load((ROOT / "train" / "configs" / path).read_text())


# (page, a regex whose groups are numbers, the values they must be, from the source of truth)
FACTS = [
    ("docs/evaluation.md", r"5 demos, (\d+) seeds, (\d+) steps\s+evaluated at (\d+) and (\d+) on (\d+) episodes of ≤ (\d+) steps",
     lambda: [len(_profile("sample")["control"]["seeds"]), _profile("sample")["control"]["steps"],
              _profile("sample")["control"]["eval_every"], _profile("sample")["control"]["steps"],
              _profile("sample")["control"]["episodes"], _profile("sample")["control"]["horizon"]]),
    ("docs/evaluation.md", r"\((\d+) train / (\d+) test images",
     lambda: [_params()["proxy"]["grasp"]["n_train"], _params()["proxy"]["grasp"]["n_test"]]),
    ("docs/evaluation.md", r"\((\d+) sequences of 21 images",
     lambda: [_params()["proxy"]["refer"]["sequences"]]),
    ("docs/claims.md", r"on (\d+) clips and (\d+) epochs",
     lambda: [_params()["sample"]["clips"], _recipe("base.yaml")["trainer"]["max_epochs"]]),
    ("docs/training.md", r"`paper`: ViT-S, (\d+) epochs, batch (\d+)",
     lambda: [_recipe("paper/base.yaml")["trainer"]["max_epochs"], _recipe("paper/base.yaml")["data"]["batch_size"]
              * _recipe("paper/base.yaml")["trainer"].get("accumulate_grad_batches", 1)
              * (_recipe("paper/base.yaml")["trainer"].get("devices", 1) if isinstance(
                  _recipe("paper/base.yaml")["trainer"].get("devices", 1), int) else 1)]),
]


@pytest.mark.parametrize("page, pattern, truth", FACTS, ids=[f"{p}:{r[:30]}" for p, r, _ in FACTS])
def test_statements_about_one_setting_say_what_it_is(page, pattern, truth):
    text = re.sub(r"\s+", " ", (ROOT / page).read_text())
    m = re.search(pattern.replace(r"\s+", " "), text)
    assert m, f"{page} no longer says {pattern!r}: update FACTS with the page"
    assert [int(g) for g in m.groups()] == truth(), f"{page}: {m.group(0)!r}"
