"""One way for every task to turn `--model` into what it runs (eval/driver.resolve), and the head-task
protocol's parts (eval/protocol.py) as grasp and refer supply them."""
from types import SimpleNamespace

import pytest

from eval import driver
from eval.baselines import GRASP, REFER, Baseline
from eval.command import UsageError
from eval.grasp.task import TASK as GRASP_TASK
from eval.protocol import seeds_of
from eval.refer.task import TASK as REFER_TASK


def test_resolve_gives_the_baseline_then_the_oracle_then_the_loader():
    calls = []
    baselines = {"time": lambda seed: ("time", seed)}
    oracle = lambda: "ORACLE"   # noqa: E731
    load = lambda spec, seed: calls.append((spec, seed)) or ("net", spec)   # noqa: E731
    assert driver.resolve("time", 3, oracle, baselines, load) == ("time", 3)
    assert driver.resolve("oracle", 3, oracle, baselines, load) == "ORACLE"
    assert driver.resolve("runs/x/export", 3, oracle, baselines, load) == ("net", "runs/x/export")
    assert driver.resolve("oracle", 3, None, baselines, load) == ("net", "oracle")   # a task without an oracle
    assert calls == [("runs/x/export", 3), ("oracle", 3)]


@pytest.mark.parametrize("task, names", [(GRASP_TASK, GRASP), (REFER_TASK, REFER)])
def test_head_tasks_resolve_their_own_baselines_and_refuse_interfaces_for_them(task, names):
    for name in names:
        opts = driver.HeadOptions(model=name, data="unused")
        got = driver.head_model(task, opts, 7)
        assert isinstance(got, Baseline) and got.name == name
        with pytest.raises(UsageError, match="--interface released"):
            driver.head_model(task, driver.HeadOptions(model=name, data="unused", interface="released"), 7)
    with pytest.raises(UsageError, match="--model no/such/checkpoint"):
        driver.head_model(task, driver.HeadOptions(model="no/such/checkpoint", data="unused"), 7)


def test_head_seeds_stride_from_the_first_and_every_headline_metric_is_a_test_score():
    assert seeds_of(SimpleNamespace(seed=7, seeds=3)) == [7, 1007, 2007]
    assert set(GRASP_TASK.headline.values()) == {"p99", "p95", "p90", "top1"}
    assert set(REFER_TASK.headline.values()) == {"total_acc25", "free_acc25", "touching_acc25", "stacked_acc25"}
    assert REFER_TASK.language and not GRASP_TASK.language


def test_the_one_loop_takes_a_step_per_minibatch_and_yields_its_loss():
    import torch

    from eval.fit import random_batches, steps
    torch.manual_seed(0)
    x = torch.randn(64, 3)
    y, net = x @ torch.tensor([[1.0], [-2.0], [0.5]]), torch.nn.Linear(3, 1)
    opt = torch.optim.SGD(net.parameters(), lr=0.05)
    draw = lambda: list(random_batches(64, 8, 40, torch.Generator().manual_seed(1)))   # noqa: E731
    assert all(torch.equal(a, b) for a, b in zip(draw(), draw())) and len(draw()) == 40
    loss = lambda ids: torch.nn.functional.mse_loss(net(x[ids]), y[ids])   # noqa: E731
    with torch.no_grad():
        before = loss(torch.arange(64)).item()
    losses = list(steps(net, opt, draw(), loss))
    assert len(losses) == 40 and all(isinstance(v, float) for v in losses)
    with torch.no_grad():
        assert loss(torch.arange(64)).item() < before / 4       # the updates were taken
