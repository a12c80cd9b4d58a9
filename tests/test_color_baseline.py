"""The colour baseline (Alg. 1) and its SVM variants on a small generated set."""

import json

import pytest

from perception.color.models import LoadColorModel
from perception.datasets.coco import DatasetError, LoadCocoSplit
from perception.datasets.generate import GenerateDataset
from perception.evaluation.run import RunEvaluation
from scrapsort.cli import main
from scrapsort.scenario import LoadScenario

# Pieces spread apart, so that every piece is its own component and its aluminium is in view.
# (With 3-4 pieces an image, three pieces of one test image touched and were merged into one
# component; merges are what the benchmark measures, not what this test is about.)
SPARSE = ("{dataset: {pieces_per_image: [2, 3], test_fraction: 0.3, settle_time: 0.6, "
          "spreads: {sparse: 1.0}}}")


@pytest.fixture(scope="module")
def sparse_dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("sparse") / "cu-cual"
    scenario = LoadScenario(name_or_file="cu-cual", overrides=SPARSE)
    GenerateDataset(scenario, scenario_name="cu-cual", images=21, seed=7, out=out)
    return out


@pytest.fixture(scope="module")
def color_report(sparse_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    return RunEvaluation(model="color", dataset=sparse_dataset, train_dataset=None, out=out), out


def test_color_baseline_separates_copper_from_copper_with_aluminium(color_report):
    report, _ = color_report
    cu, cual = report.metrics.per_class["Cu"], report.metrics.per_class["CuAl"]
    assert cual.true_count >= 5 and cu.true_count >= 10
    for metric in (cu, cual):
        assert metric.precision >= 0.75 and metric.recall >= 0.75, metric


def test_tuned_values_are_saved_and_the_saved_model_predicts_the_same(color_report,
                                                                      sparse_dataset):
    report, out = color_report
    header = json.loads((out / "color.model.json").read_text())
    assert header["kind"] == "color" and header["classes"] == ["Cu", "CuAl"]
    assert header["segmentation"]["kernel_size"] in (5, 7, 9)
    assert header["segmentation"]["background"], "background boxes were tuned"
    assert 0.0 <= header["pixel_counting"]["epsilon"] < 1.0
    reloaded = RunEvaluation(model="color", dataset=sparse_dataset, train_dataset=None,
                             out=None, load_model=out / "color.model.json")
    assert reloaded.metrics == report.metrics
    assert "precision" in (out / "color.md").read_text()
    assert json.loads((out / "color.json").read_text())["per_class"]["CuAl"]["right"] == (
        report.metrics.per_class["CuAl"].right)


def test_svm_variants_fit_and_classify(sparse_dataset):
    test = LoadCocoSplit(sparse_dataset, "test")
    for model in ("svm-hsv", "svm-rgb"):
        report = RunEvaluation(model=model, dataset=sparse_dataset, train_dataset=None,
                               out=None)
        assert report.metrics.images == len(test.images)
        right = sum(metric.right for metric in report.metrics.per_class.values())
        assert right >= 0.7 * report.metrics.instances
        assert 0.0 <= report.mask_map["mAP"] <= 1.0


def test_corrupt_or_mismatched_model_files_are_refused(color_report, sparse_dataset, tmp_path,
                                                       capsys):
    _, out = color_report
    broken = tmp_path / "broken.model.json"
    broken.write_text("{ not json")
    with pytest.raises(DatasetError, match="corrupt or unreadable colour model"):
        LoadColorModel(broken)
    with pytest.raises(DatasetError, match="do not match the dataset"):
        LoadColorModel(out / "color.model.json", expected_classes=("Al", "Cu", "brass"))
    assert main(["evaluate", "--model", "svm-hsv", "--dataset", str(sparse_dataset),
                 "--load-model", str(broken)]) == 2
    assert "corrupt or unreadable colour model" in capsys.readouterr().err
    assert main(["evaluate", "--model", "svm-hsv", "--dataset", str(sparse_dataset),
                 "--load-model", str(out / "color.model.json")]) == 2
    assert "holds a 'color' model, not 'svm-hsv'" in capsys.readouterr().err
