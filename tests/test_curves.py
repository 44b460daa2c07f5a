"""The loss curves `dvc plots` overlays: one long file per term, a line per model, bytes from the logs alone."""
import csv

from eval.cli import main as eval_main
from eval.curves import terms, write_curves

HEADER = "epoch,step,train/loss_epoch,train/loss_step,train/lr,train/recon_step,val/loss,val/recon\n"


def log(path, rows):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(HEADER + "".join(rows))


def test_terms_are_step_and_validation_columns():
    assert terms(HEADER.strip().split(",")) == {"train-loss": "train/loss_step", "train-recon": "train/recon_step",
                                                "val-loss": "val/loss", "val-recon": "val/recon"}


def test_one_file_per_term_with_every_model(tmp_path):
    log(tmp_path / "logs" / "v-cond.csv", ["0,0,,2.5,0.001,1.25,,\n", "0,1,,2.0,0.001,1.0,,\n", "0,1,2.2,,,,1.9,0.95\n"])
    log(tmp_path / "logs" / "r-r3m.csv", ["0,1,,3.0,0.001,,,\n", "0,0,,3.5,0.001,,,\n"])
    names = write_curves(tmp_path / "logs", tmp_path / "curves")
    assert names == ["train-loss", "train-recon", "val-loss", "val-recon"]
    rows = list(csv.reader(open(tmp_path / "curves" / "train-loss.csv")))
    assert rows == [["model", "step", "value"], ["r-r3m", "0", "3.5"], ["r-r3m", "1", "3.0"],
                    ["v-cond", "0", "2.5"], ["v-cond", "1", "2.0"]]       # model then step order, values as logged
    assert {r[0] for r in csv.reader(open(tmp_path / "curves" / "train-recon.csv"))} == {"model", "v-cond"}
    before = {p.name: p.read_bytes() for p in (tmp_path / "curves").iterdir()}
    (tmp_path / "logs" / "v-cond.csv").write_text(HEADER.replace(",train/recon_step", "").replace(",val/recon", "")
                                                  + "0,0,,2.5,0.001,\n")
    write_curves(tmp_path / "logs", tmp_path / "curves")
    after = {p.name: p.read_bytes() for p in (tmp_path / "curves").iterdir()}
    assert set(after) == {"train-loss.csv"}              # terms no model logs any more are gone
    assert after["train-loss.csv"] != before["train-loss.csv"]
    write_curves(tmp_path / "logs", tmp_path / "curves")
    assert {p.name: p.read_bytes() for p in (tmp_path / "curves").iterdir()} == after


def test_bad_logs_exit_2_naming_the_file(tmp_path, capsys):
    (tmp_path / "logs").mkdir()
    assert eval_main(["curves", "--logs", str(tmp_path / "logs"), "--out", str(tmp_path / "c")]) == 2
    assert "no training logs" in capsys.readouterr().err
    (tmp_path / "logs" / "x.csv").write_text("a,b\n1,2\n")
    assert eval_main(["curves", "--logs", str(tmp_path / "logs"), "--out", str(tmp_path / "c")]) == 2
    assert "x.csv" in capsys.readouterr().err
