"""The reproduction study's machinery on a tiny dataset: a run, its record, skipping, the held-out scores, the table."""
from __future__ import annotations

import dataclasses
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import write_tiny_dataset
from lib.registry import REPO_ROOT, get_script
from lib.study import oracle, records, reproduce, studies, tables
from lib.study.pipeline import RUN_DATA_FILE, Run, ensure_benchmark, train
from lib.study.records import DECODING_RULES, RESULTS_DIR_VARIABLE, Budget, load_records, parse_seeds, record_path
from lib.study.reproduce import complete_run, execute_run, run_study, score_holdout, score_rule
from lib.study.studies import STUDIES, get_study
from lib.study.tables import rules_table, seed_agreement, study_table, val_curve_figure
from lib.synthetic import FrameRange, generate_dataset
from lib.utils.errors import ConfigError, DataError
from lib.utils.machine import cpu_description


@pytest.fixture()
def study_env(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    write_tiny_dataset(tmp_path / "data" / "synth_ir", {"train": 2, "val": 1, "test": 1}, num_frames=10)
    monkeypatch.setenv("CMRTRACK_DATA_DIR", str(tmp_path / "data"))
    monkeypatch.setenv(RESULTS_DIR_VARIABLE, str(tmp_path / "results"))
    return tmp_path


TINY = Budget(epochs=2, samples_per_epoch=32, eval_every=1)
TINY_OPTIONS = ("TRAIN.BATCH_SIZE=16", "TRAIN.NUM_WORKER=0", "DATA.VAL.SAMPLE_PER_EPOCH=16")


def test_a_run_has_one_colour_in_both_panels_of_the_val_curve_figure(study_env: Path) -> None:
    baseline, full = STUDIES["main"]
    large = {"large_val_auc": {"1": 50.0, "2": 55.0}, "large_val": {"root": "synth_ir_val40", "sequences": 40}}
    for variant, seed, rules in ((baseline, 0, {}), (baseline, 1, {}), (full, 0, {"large_val": large}),
                                 (full, 1, {"large_val": large})):
        record = {"variant": dataclasses.asdict(variant), "seed": seed, "budget": dataclasses.asdict(TINY),
                  "val_auc": {"1": 40.0, "2": 45.0}, "chosen_epoch": 2,
                  "test": {"auc": 50.0, "p": 60.0, "p_norm": 55.0, "sa": 51.0}, "rules": rules}
        path = record_path(variant, seed, TINY)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(record))
    study_axes, large_axes = val_curve_figure("main", TINY).axes
    colours = [{line.get_label(): line.get_color() for line in ax.get_lines()} for ax in (study_axes, large_axes)]
    assert len(colours[0]) == 4 and len(set(colours[0].values())) == 4
    assert set(colours[1]) == {f"{full.label}, seed 0", f"{full.label}, seed 1"}
    assert all(colours[1][label] == colours[0][label] for label in colours[1])


def test_a_run_leaves_a_record_and_a_rerun_skips_it(study_env: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    baseline = STUDIES["main"][0]
    variant = type(baseline)(**{**baseline.__dict__, "cfg_options": TINY_OPTIONS})
    monkeypatch.setitem(STUDIES, "main", (variant,))
    data = study_env / "data" / "synth_ir"
    record = execute_run(variant, 0, TINY, data, study_env / "out")
    path = record_path(variant, 0, TINY)
    assert path.name == "ostrack__seed0__2x32v1.json"
    assert path.is_file() and json.loads(path.read_text()) == json.loads(json.dumps(record))
    assert set(record["val_auc"]) == {"1", "2"} and record["chosen_epoch"] in (1, 2)
    assert 0.0 <= record["test"]["auc"] <= 100.0 and record["sequences"] == {"val": 1, "test": 1}
    per_sequence = record["test"]["sequence_auc"]
    assert list(per_sequence) == ["seq_000"] and per_sequence["seq_000"] == pytest.approx(record["test"]["auc"])
    mtime = path.stat().st_mtime_ns
    run_study("main", [0], TINY, data, study_env / "out")
    assert path.stat().st_mtime_ns == mtime
    assert f"{record['test']['auc']:.1f}" not in study_table("main")  # the default budget has no runs
    table = study_table("main", TINY)
    assert "OSTrack baseline" in table and f"{record['test']['auc']:.1f}" in table
    assert (study_env / "results" / "main__2x32v1.md").is_file()
    assert (study_env / "results" / "main__2x32v1_val_auc.png").is_file()
    assert (study_env / "out" / "ostrack" / "seed0__2x32v1" / "checkpoints").is_dir()
    assert "held-out AUC" in table
    assert "No run was scored on a held-out set" in (study_env / "results" / "main__2x32v1.md").read_text()

    holdout = study_env / "holdout"
    write_tiny_dataset(holdout, {"test": 2}, num_frames=10)
    run_study("main", [0], TINY, data, study_env / "out", holdout_root=holdout)
    scored = json.loads(path.read_text())
    assert {k: scored[k] for k in record} == json.loads(json.dumps(record))
    assert scored["holdout"]["sequences"] == 2 and scored["holdout"]["root"] == "holdout"
    assert 0.0 <= scored["holdout"]["auc"] <= 100.0
    held_out_results = study_env / "out" / "ostrack" / "seed0__2x32v1" / "test" / "tracking_results" / "ostrack"
    assert (held_out_results / "vit_tiny_synth_2060" / "synth_ir_test").is_dir()
    header, _, row = study_table("main", TINY).splitlines()
    cells = dict(zip([c.strip() for c in header.split("|")], [c.strip() for c in row.split("|")]))
    assert cells["variant"] == "OSTrack baseline" and cells["held-out AUC"] == f"{scored['holdout']['auc']:.1f}"
    assert "`holdout` (2 sequences)" in (study_env / "results" / "main__2x32v1.md").read_text()
    assert "invert crossovers" not in study_table("main", TINY)
    inverted = study_env / "holdout_invert"
    write_tiny_dataset(inverted, {"test": 3}, num_frames=10)
    run_study("main", [0], TINY, data, study_env / "out", holdout_root=holdout, holdout_invert_root=inverted)
    both = json.loads(path.read_text())
    assert {k: both[k] for k in scored} == scored
    assert both["holdout_invert"]["sequences"] == 3 and both["holdout_invert"]["root"] == "holdout_invert"
    assert records.rule_aucs(both, None)["holdout_invert"] == both["holdout_invert"]["auc"]
    assert reproduce.results_folder(variant, both, study_env / "out", None, "holdout_invert") == \
        (held_out_results / "vit_tiny_synth_2082" / "synth_ir_test").resolve()
    assert len(list((held_out_results / "vit_tiny_synth_2082" / "synth_ir_test").glob("seq_00[0-9].txt"))) == 3
    header, _, row = study_table("main", TINY).splitlines()
    cells = dict(zip([c.strip() for c in header.split("|")], [c.strip() for c in row.split("|")]))
    assert cells["held-out AUC, invert crossovers"] == f"{both['holdout_invert']['auc']:.1f}"
    assert cells["held-out AUC"] == f"{both['holdout']['auc']:.1f}" and cells["its ΔAUC"] == "-"
    run_study("main", [0], TINY, data, study_env / "out")  # rewrites the tables from the records
    assert "Invert crossovers: the chosen checkpoint tracked once on `holdout_invert` (3 sequences)" in \
        (study_env / "results" / "main__2x32v1.md").read_text()
    path.write_text(json.dumps(scored))
    mtime = path.stat().st_mtime_ns
    shutil.rmtree(study_env / "out" / "ostrack" / "seed0__2x32v1" / "checkpoints")
    run_study("main", [0], TINY, data, study_env / "out", holdout_root=holdout)  # scored: no checkpoint needed
    assert path.stat().st_mtime_ns == mtime
    del scored["test"]["sequence_auc"]  # a record from before they were kept: added from the result files
    path.write_text(json.dumps(scored))
    run_study("main", [0], TINY, data, study_env / "out", holdout_root=holdout)
    assert json.loads(path.read_text())["test"]["sequence_auc"] == record["test"]["sequence_auc"]
    other = study_env / "holdout_other"
    with pytest.raises(ConfigError, match="seed0__2x32v1.json: its held-out set was scored on holdout, not on "
                                          "holdout_other as given now"):
        score_holdout(variant, 0, TINY, other, study_env / "out")
    del scored["holdout"]
    path.write_text(json.dumps(scored))
    with pytest.raises(ConfigError, match="ostrack__seed0__2x32v1.json: the held-out set needs"):
        score_holdout(variant, 0, TINY, holdout, study_env / "out")


def test_jobs_train_runs_at_once_in_processes_of_their_own(study_env: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    baseline = STUDIES["main"][0]
    good = type(baseline)(**{**baseline.__dict__, "cfg_options": TINY_OPTIONS})
    bad = type(baseline)(**{**baseline.__dict__, "name": "broken", "cfg_options": ("TRAIN.NO_SUCH_KEY=1",)})
    monkeypatch.setitem(STUDIES, "main", (good, bad))
    data = study_env / "data" / "synth_ir"
    with pytest.raises(ConfigError, match="TRAIN.NO_SUCH_KEY"):
        run_study("main", [0], TINY, data, study_env / "out", jobs=2)
    record = json.loads(record_path(good, 0, TINY).read_text())  # the run in progress was let finish
    assert record["torch_threads"] == reproduce.job_threads(2) and record["sequences"] == {"val": 1, "test": 1}
    assert record["cpu"] == cpu_description()
    assert not record_path(bad, 0, TINY).exists()
    monkeypatch.setitem(STUDIES, "main", (good, type(good)(**{**good.__dict__, "name": "again"})))
    run_study("main", [0, 1], TINY, data, study_env / "out", only=("again",), jobs=2)
    again = [json.loads(record_path(STUDIES["main"][1], seed, TINY).read_text()) for seed in (0, 1)]
    assert [r["seed"] for r in again] == [0, 1]
    assert again[0]["val_auc"] == record["val_auc"] and again[0]["test"]["auc"] == record["test"]["auc"]
    assert (study_env / "results" / "main__2x32v1.md").is_file()
    with pytest.raises(ConfigError, match="--jobs must be at least 1, got 0"):
        run_study("main", [0], TINY, data, study_env / "out", jobs=0)


def test_a_benchmark_of_another_crossover_model_seed_or_frame_count_is_refused(tmp_path: Path) -> None:
    root = tmp_path / "synth_ir_holdout"
    generate_dataset(root, 1, [("test", 1)], FrameRange(3, 3), progress=False)
    ensure_benchmark(root, {"test": 1}, "3", seed=1)
    with pytest.raises(ConfigError, match="synth_config.json: the benchmark at .* has 'fade' crossovers, this "
                                          "option needs 'invert'"):
        ensure_benchmark(root, {"test": 1}, "3", seed=1, crossover="invert")
    with pytest.raises(ConfigError, match="generated with seed 1 and frames 3:3, not seed 2 and frames 3; use "
                                          "another folder"):
        ensure_benchmark(root, {"test": 1}, "3", seed=2)
    with pytest.raises(ConfigError, match="not seed 1 and frames 4"):
        ensure_benchmark(root, {"test": 1}, "4", seed=1)
    (root / "synth_config.json").unlink()
    ensure_benchmark(root, {"test": 1}, "3", seed=1)  # a folder without a config passes for the default model
    with pytest.raises(ConfigError, match="no synth_config.json, so not a benchmark with 'invert' crossovers"):
        ensure_benchmark(root, {"test": 1}, "3", seed=1, crossover="invert")


def test_training_reads_the_given_benchmark_and_its_folder_keeps_it(study_env: Path) -> None:
    """``train(run, data)`` trains on ``data``, not on env_settings' folder (here without a train split), and a
    run folder that trained on one benchmark refuses another one."""
    other = write_tiny_dataset(study_env / "other" / "synth_ir", {"train": 2, "val": 1}, num_frames=10)
    shutil.rmtree(study_env / "data" / "synth_ir" / "train")
    run = Run(name="ostrack", script="ostrack", config="vit_tiny_synth", seed=0, save_dir=study_env / "run",
              cfg_options=(*TINY_OPTIONS, "TRAIN.EPOCH=1", "DATA.TRAIN.SAMPLE_PER_EPOCH=32",
                           "TRAIN.VAL_EPOCH_INTERVAL=0"))
    assert train(run, other).is_file()
    assert json.loads((run.save_dir / RUN_DATA_FILE).read_text()) == {"synth_ir_dir": str(other.resolve())}
    with pytest.raises(ConfigError, match=f"{RUN_DATA_FILE}: .* holds a run on the benchmark .*other/synth_ir, not "
                                          ".*data/synth_ir; use another output folder"):
        train(run, study_env / "data" / "synth_ir")
    with pytest.raises(DataError, match="synth_ir/train: dataset folder not found"):
        train(dataclasses.replace(run, save_dir=study_env / "run2"))


def test_every_study_variant_loads_and_unknown_studies_are_refused() -> None:
    for study in STUDIES:
        for variant in get_study(study):
            cfg = get_script(variant.script).load_config(variant.config, list(variant.cfg_options))
            assert cfg.MODEL.BACKBONE.TYPE == "vit_custom"
            factor = 6.0 if study == "search_factor" else 4.0
            assert (cfg.DATA.SEARCH.FACTOR, cfg.TEST.SEARCH_FACTOR) == (factor, factor)
            assert variant.name.endswith("_sf6") == (study == "search_factor")
    names = [v.name for study in STUDIES.values() for v in study]
    assert len({(v.name, v.config, v.cfg_options) for study in STUDIES.values() for v in study}) == len(set(names))
    params = {v.name for v in get_study("params")}
    assert {"gamma_0.8", "gamma_1.2", "alpha_0.3", "alpha_0.7", "beta_0.3", "beta_0.7", "m_0.08", "m_0.16"} <= params
    with pytest.raises(ConfigError, match="--study"):
        get_study("everything")
    with pytest.raises(ConfigError, match="no option MODEL.CMR.MOTION_GRID=patch to switch"):
        studies._switch_option(get_study("search_factor")[-1], "MODEL.CMR.MOTION_GRID=patch", "X=1", "_x", "")


def _write_record(variant, seed: int, test_auc: float, holdout_auc: float | None, val_auc: float = 50.0,
                  rules: dict[str, dict[str, float]] | None = None, rule_epochs: dict[str, int] | None = None) -> None:
    """A finished run's record; ``rules`` maps a rule name to its AUC per split, ``rule_epochs`` a rule name to
    the epoch it tracked."""
    scores = {"auc": test_auc, "p": 0.0, "p_norm": 0.0, "sa": 0.0, "fps": 1.0}
    record = {"variant": dataclasses.asdict(variant), "seed": seed, "budget": dataclasses.asdict(Budget()),
              "cfg_options": [], "val_auc": {"10": 99.0, "12": val_auc}, "chosen_epoch": 12, "test": scores,
              "sequences": {"val": 8, "test": 20}, "wall_time_s": {"train": 1.0, "evaluate": 1.0}}
    if holdout_auc is not None:
        record["holdout"] = {**scores, "auc": holdout_auc, "sequences": 60, "root": "synth_ir_holdout",
                             "wall_time_s": 1.0}
    if rules:
        record["rules"] = {name: {"options": [], **{split: {**scores, "auc": auc} for split, auc in aucs.items()}}
                           for name, aucs in rules.items()}
        for name, epoch in (rule_epochs or {}).items():
            record["rules"][name]["epoch"] = epoch
    path = record_path(variant, seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record))


def test_table_deltas_pair_each_row_with_the_reference_runs_of_the_same_seeds(study_env: Path) -> None:
    baseline, *_, full = get_study("ablation")
    for seed, test_auc, holdout_auc in ((0, 60.0, 50.0), (1, 70.0, 54.0), (2, 90.0, None)):
        _write_record(baseline, seed, test_auc, holdout_auc)
    _write_record(full, 1, 75.0, 57.0)  # one seed: compared with the baseline's seed 1, not with its mean
    header, _, *rows = study_table("ablation").splitlines()
    names = [c.strip() for c in header.split("|")]
    table = {cells["variant"]: cells for cells in
             (dict(zip(names, [c.strip() for c in row.split("|")])) for row in rows)}
    delta = next(name for name in names if name.startswith("ΔAUC vs"))
    assert table["CMRTrack"][delta] == "+5.0" and table["CMRTrack"]["held-out ΔAUC"] == "+3.0"
    assert table["OSTrack baseline"]["AUC"] == "73.3 ± 15.3"
    assert table["OSTrack baseline"]["held-out AUC"] == "52.0 ± 2.8"
    assert table["OSTrack baseline"][delta] == "-" and table["w/o score fusion"]["AUC"] == "-"
    sf6_baseline, _, sf6_full, sf6_fbn, *_ = get_study("search_factor")
    _write_record(sf6_baseline, 0, 60.0, 50.0)
    _write_record(sf6_full, 0, 66.0, 49.0)
    rows = {row.split("|")[1].strip(): row for row in study_table("search_factor").splitlines()}
    assert "| +6.0 " in rows[sf6_full.label] and "| +6.0 " not in rows[sf6_fbn.label]


def test_the_tables_budget_line_times_training_evaluation_and_every_held_out_set(study_env: Path) -> None:
    baseline, *_ = get_study("ablation")
    for seed in (0, 1):
        _write_record(baseline, seed, 60.0, 50.0)
        path = record_path(baseline, seed)
        record = json.loads(path.read_text())
        record["wall_time_s"] = {"train": 60.0, "evaluate": 30.0}
        record["holdout"]["wall_time_s"] = 60.0
        record["holdout_invert"] = {**record["holdout"], "wall_time_s": 90.0}
        path.write_text(json.dumps(record))
    text = tables.write_tables("ablation").read_text()
    assert "; 2 runs, 8 min of wall time (training, evaluation and the held-out sets;" in text


def test_rules_table_marks_the_rule_with_the_best_mean_val_auc_over_all_seeds(study_env: Path) -> None:
    baseline, no_cf, *_, full = get_study("ablation")
    assert rules_table("ablation") is None
    large = {"val": 99.0, "test": 10.0}  # another checkpoint: a reference, never chosen
    _write_record(baseline, 0, 60.0, 50.0, rules={"no_window": {"val": 55.0, "test": 62.0, "holdout": 49.0},
                                                  "large_val": large}, rule_epochs={"large_val": 8})
    _write_record(baseline, 1, 70.0, 54.0, rules={"no_window": {"val": 47.0, "test": 71.0}, "large_val": large},
                  rule_epochs={"large_val": 4})
    _write_record(full, 0, 65.0, None, rules={"no_window": {"val": 80.0},  # seed 1 missing: cannot be chosen
                                              "window_on_appearance": {"val": 49.0}})
    _write_record(full, 1, 66.0, None, rules={"window_on_appearance": {"val": 51.0}})  # ties the default
    _write_record(no_cf, 0, 64.0, None)  # no rule scored: not in the table
    header, _, *rows = rules_table("ablation").splitlines()
    names = [c.strip() for c in header.split("|")]
    table = {(cells["variant"], cells["decoding"]): cells for cells in
             (dict(zip(names, [c.strip() for c in row.split("|")])) for row in rows)}
    default = "Hann window on the decoded map (default)"
    unwindowed = DECODING_RULES["no_window"].label
    appearance = DECODING_RULES["window_on_appearance"].label
    large_val = DECODING_RULES["large_val"].label
    assert sorted(table) == sorted([("OSTrack baseline", default), ("OSTrack baseline", unwindowed),
                                    ("OSTrack baseline", large_val),
                                    ("CMRTrack", default), ("CMRTrack", unwindowed), ("CMRTrack", appearance)])
    assert table["OSTrack baseline", large_val]["val AUC (per seed; mean)"] == "99.0, 99.0; 99.0"
    assert table["OSTrack baseline", large_val]["chosen on val"] == ""
    assert [table["OSTrack baseline", rule]["epochs"] for rule in (default, unwindowed, large_val)] == \
        ["12,12", "12,12", "8,4"]
    ostrack_default, ostrack_unwindowed = table["OSTrack baseline", default], table["OSTrack baseline", unwindowed]
    assert ostrack_default["val AUC (per seed; mean)"] == "50.0, 50.0; 50.0"  # the chosen epoch's val pass
    assert ostrack_default["test AUC (per seed; mean)"] == "60.0, 70.0; 65.0"
    assert ostrack_unwindowed["val AUC (per seed; mean)"] == "55.0, 47.0; 51.0"
    assert ostrack_unwindowed["held-out AUC (per seed; mean)"] == "49.0, -"  # seed 1 has no held-out pass
    assert ostrack_unwindowed["chosen on val"] == "yes" and ostrack_default["chosen on val"] == ""
    assert table["CMRTrack", unwindowed]["val AUC (per seed; mean)"] == "80.0, -"  # seed 1 not scored with it
    assert table["CMRTrack", unwindowed]["epochs"] == "12,-"
    assert [table["CMRTrack", rule]["chosen on val"] for rule in (default, unwindowed, appearance)] == ["yes", "", ""]
    assert table["CMRTrack", default]["held-out AUC (per seed; mean)"] == "-"


def test_a_decoding_rule_tracks_its_checkpoint_once_per_split(study_env: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    baseline = STUDIES["main"][0]
    variant = type(baseline)(**{**baseline.__dict__, "cfg_options": TINY_OPTIONS})
    monkeypatch.setitem(STUDIES, "main", (variant,))
    data, out, holdout, large = (study_env / "data" / "synth_ir", study_env / "out", study_env / "holdout",
                                 study_env / "val40")
    write_tiny_dataset(holdout, {"test": 2}, num_frames=10)
    write_tiny_dataset(large, {"val": 2}, num_frames=10)
    record = execute_run(variant, 0, TINY, data, out)
    tracked = []
    real_track = reproduce.track

    def spy(run, dataset, sequences, epoch, **kwargs):
        tracked.append((dataset, len(sequences), epoch, kwargs["run_id"], run.cfg_options[-1]))
        return real_track(run, dataset, sequences, epoch, **kwargs)

    monkeypatch.setattr(reproduce, "track", spy)
    rules = [DECODING_RULES["no_window"], DECODING_RULES["window_on_appearance"],  # the second is cmrtrack's only
             DECODING_RULES["last_epoch"], DECODING_RULES["large_val"]]
    run_study("main", [0], TINY, data, out, holdout_root=holdout, rules=rules, large_val_root=large)
    path = record_path(variant, 0, TINY)
    scored = json.loads(path.read_text())
    chosen, last, base_option = record["chosen_epoch"], TINY.epochs, "TRAIN.VAL_EPOCH_INTERVAL=1"
    large_epoch = scored["rules"]["large_val"]["epoch"]

    def default_decoding(epoch: int) -> list[tuple]:
        """A checkpoint already tracked with default decoding is read from that pass's folders."""
        test_id, holdout_id = (None, 2060) if epoch == chosen else (2074, 2075) if epoch == last else (2076, 2077)
        return [("synth_ir_val", 1, epoch, epoch, base_option), ("synth_ir_test", 1, epoch, test_id, base_option),
                ("synth_ir_test", 2, epoch, holdout_id, base_option)]

    assert tracked == [("synth_ir_test", 2, chosen, 2060, base_option),
                       ("synth_ir_val", 1, chosen, 2070, "TEST.WINDOW=False"),
                       ("synth_ir_test", 1, chosen, 2070, "TEST.WINDOW=False"),
                       ("synth_ir_test", 2, chosen, 2071, "TEST.WINDOW=False"),
                       *default_decoding(last),
                       ("synth_ir_val", 2, 1, 1001, base_option), ("synth_ir_val", 2, 2, 1002, base_option),
                       *default_decoding(large_epoch)]
    assert set(scored["rules"]) == {"no_window", "last_epoch", "large_val"}
    assert scored["rules"]["no_window"]["options"] == ["TEST.WINDOW=False"]
    assert [scored["rules"][name]["epoch"] for name in ("no_window", "last_epoch")] == [chosen, last]
    assert scored["rules"]["last_epoch"]["val"]["auc"] == scored["val_auc"][str(last)]  # the training's val pass
    entry = scored["rules"]["large_val"]
    assert entry["large_val"] == {"root": "val40", "sequences": 2} and set(entry["large_val_auc"]) == {"1", "2"}
    assert large_epoch == max((auc, int(e)) for e, auc in entry["large_val_auc"].items())[1]
    for name, epoch in (("last_epoch", last), ("large_val", large_epoch)):
        if epoch == chosen:  # the study's own test and held-out passes, read again
            assert {key: scored["rules"][name]["test"][key] for key in scored["test"]} == scored["test"]
            assert scored["rules"][name]["holdout"]["auc"] == scored["holdout"]["auc"]
        else:  # tracked afresh (run ids 2074 / 2075 or 2076 / 2077 above)
            assert [scored["rules"][name][split]["sequences"] for split in ("test", "holdout")] == [1, 2]
    assert [scored["rules"]["no_window"][split]["sequences"] for split in ("val", "test", "holdout")] == [1, 1, 2]
    assert [len(scored["rules"]["no_window"][split]["sequence_auc"]) for split in ("val", "test", "holdout")] == \
        [1, 1, 2]
    results = out / "ostrack" / "seed0__2x32v1" / "test" / "tracking_results" / "ostrack"
    assert (results / "vit_tiny_synth_2070" / "synth_ir_val").is_dir()
    assert (results / "vit_tiny_synth_2071" / "synth_ir_test").is_dir()
    assert (results / "vit_tiny_synth_1002" / "synth_ir_val").is_dir()
    text = (study_env / "results" / "main__2x32v1.md").read_text()
    assert "## Decoding rules" in text and "| OSTrack baseline | no Hann window" in text
    mtime = path.stat().st_mtime_ns
    tracked.clear()
    run_study("main", [0], TINY, data, out, holdout_root=holdout, rules=rules, large_val_root=large)
    assert tracked == [] and path.stat().st_mtime_ns == mtime
    with pytest.raises(ConfigError, match="'window_on_appearance' applies to cmrtrack, not ostrack"):
        score_rule(variant, 0, TINY, rules[1], data, out)
    with pytest.raises(ConfigError, match="rule 'large_val''s checkpoint choice was scored on val40, not on val8"):
        score_rule(variant, 0, TINY, rules[3], data, out, large_val_root=study_env / "val8")
    changed = dataclasses.replace(rules[0], options=("TEST.WINDOW=True",))
    with pytest.raises(ConfigError, match=r"rule 'no_window' was scored with options \['TEST.WINDOW=False'\], not "):
        score_rule(variant, 0, TINY, changed, data, out)
    del scored["rules"]["large_val"]
    path.write_text(json.dumps(scored))
    with pytest.raises(ConfigError, match="'large_val' needs a larger val benchmark"):
        score_rule(variant, 0, TINY, rules[3], data, out)
    shutil.rmtree(out / "ostrack" / "seed0__2x32v1" / "checkpoints")
    del scored["rules"]["no_window"]["holdout"]
    path.write_text(json.dumps(scored))
    score_rule(variant, 0, TINY, rules[0], data, out)  # no held-out set asked for: nothing missing, no checkpoint
    with pytest.raises(ConfigError, match="ostrack__seed0__2x32v1.json: decoding rule 'no_window' needs"):
        score_rule(variant, 0, TINY, rules[0], data, out, holdout_root=holdout)


def test_rules_without_options_read_the_folders_that_tracked_their_checkpoint() -> None:
    record = {"chosen_epoch": 4, "budget": {"epochs": 12}}
    large = DECODING_RULES["large_val"]
    assert reproduce._results_run_ids(large, record, 4) == {"val": 4, "test": None, "holdout": 2060,
                                                            "holdout_invert": 2082}
    assert reproduce._results_run_ids(large, record, 12) == {"val": 12, "test": 2074, "holdout": 2075}
    assert reproduce._results_run_ids(large, record, 8) == {"val": 8, "test": 2076, "holdout": 2077}
    assert reproduce._results_run_ids(DECODING_RULES["no_window"], record, 4) == \
        {"val": 2070, "test": 2070, "holdout": 2071}


def test_no_pass_shares_a_results_folder_with_a_val_pass_at_any_budget() -> None:
    longest = Budget(records.MAX_EPOCHS, 2048, 1)
    val_folders = set(longest.eval_epochs()) | {records.LARGE_VAL_RUN_ID + e for e in longest.eval_epochs()}
    record = {"chosen_epoch": 1, "budget": {"epochs": records.MAX_EPOCHS}}
    fixed = [*records.HOLDOUT_RUN_IDS.values(), *oracle.ORACLE_RUN_IDS.values()]
    for rule in DECODING_RULES.values():
        ids = reproduce._results_run_ids(rule, record, 2)  # neither the chosen nor the last epoch
        fixed += [ids["test"], ids["holdout"]]
        assert (ids["val"] in fixed) if rule.options else ids["val"] == 2
    assert not set(fixed) & val_folders and len(fixed) == len(set(fixed))
    with pytest.raises(ConfigError, match=f"budget '{records.MAX_EPOCHS + 1}x2048v2': at most"):
        Budget(records.MAX_EPOCHS + 1, 2048, 2)
    with pytest.raises(ConfigError, match="budget '12x2048v0': epochs, samples per epoch and eval_every"):
        Budget(12, 2048, 0)


def test_seed_agreement_correlates_test_and_held_out_auc_over_the_runs_of_one_seed(study_env: Path) -> None:
    baseline, no_cf, no_tm, *_ = get_study("ablation")
    for variant, test_auc, holdout_auc in ((baseline, 60.0, 50.0), (no_cf, 70.0, 52.0), (no_tm, 80.0, 58.0)):
        _write_record(variant, 0, test_auc, holdout_auc)
    _write_record(no_tm, 1, 10.0, 90.0)  # another seed: not counted
    text = seed_agreement(0)
    assert "| w/o token modulation" in text and "90.0" not in text
    assert "3 runs of seed 0: Pearson r(test AUC, held-out AUC) = 0.96" in text
    assert "the 2 runs other than OSTrack: 55.0 ± 4.2 (range 52.0 to 58.0)" in text
    with pytest.raises(ConfigError, match="seed 1: 1 runs scored on the held-out set"):
        seed_agreement(1)


def test_study_agreement_command_fails_with_one_line_for_a_seed_without_held_out_runs() -> None:
    done = subprocess.run([sys.executable, str(REPO_ROOT / "tracking" / "study_agreement.py"), "--seed", "987"],
                          capture_output=True, text=True, check=False)
    assert done.returncode != 0 and done.stdout == ""
    assert done.stderr.strip().splitlines()[-1].endswith("seed 987: 0 runs scored on the held-out set, at least 3 "
                                                         "needed (run a study with --holdout)")


def test_every_committed_record_matches_its_variant_definition() -> None:
    """A record whose settings differ from its variant's definition would drop out of the tables silently."""
    variants = {variant.name: variant for variants in STUDIES.values() for variant in variants}
    records = sorted((REPO_ROOT / "docs" / "results" / "runs").glob("*.json"))
    assert records
    for path in records:
        record = json.loads(path.read_text())
        variant = variants[record["variant"]["name"]]
        budget = Budget(**record["budget"])
        assert tuple(record["variant"]["cfg_options"]) == variant.cfg_options, path.name
        assert tuple(record["cfg_options"]) == variant.cfg_options + budget.options(), path.name
        assert (record["variant"]["script"], record["variant"]["config"]) == (variant.script, variant.config)



def test_seeds_are_refused_when_repeated_and_ties_of_the_val_auc_survive_float_rounding() -> None:
    assert parse_seeds("2, 0,,1") == [2, 0, 1]
    with pytest.raises(ConfigError, match="seed 0 given more than once"):
        parse_seeds("0,1,0")
    # the same AUC summed in two orders: a tie, so the later epoch is chosen
    assert reproduce._best_epoch({2: 68.09920634920636, 4: 68.09920634920634, 6: 50.0}) == 4
    assert reproduce._best_epoch({2: 68.1, 4: 68.0}) == 2


def test_a_record_of_other_settings_is_refused_not_skipped_and_a_broken_one_is_named(study_env: Path) -> None:
    variant = STUDIES["main"][0]
    path = record_path(variant, 0, TINY)
    path.parent.mkdir(parents=True)
    stale = {"variant": {**dataclasses.asdict(variant), "cfg_options": ["MODEL.OLD=1"]}, "seed": 0,
             "budget": dataclasses.asdict(TINY), "chosen_epoch": 2, "val_auc": {"2": 50.0},
             "test": {"auc": 50.0, "p": 60.0, "p_norm": 55.0, "sa": 51.0}}
    path.write_text(json.dumps(stale))
    data = study_env / "data" / "synth_ir"
    with pytest.raises(ConfigError, match=r"ostrack__seed0__2x32v1\.json: made with other settings than variant "
                                          "'ostrack'"):
        complete_run(variant, 0, TINY, data, study_env / "out")
    assert load_records(variant, TINY) == [] and not (study_env / "out").exists()
    path.write_text('{"variant": ')
    with pytest.raises(DataError, match=r"ostrack__seed0__2x32v1\.json: not a readable run record"):
        load_records(variant, TINY)
    path.write_text("[1, 2]")
    with pytest.raises(DataError, match="not a run record"):
        complete_run(variant, 0, TINY, data, study_env / "out")
    for key, value, message in (("seed", None, "'seed' missing or not a JSON int"),
                                ("chosen_epoch", "2", "'chosen_epoch' missing or not a JSON int"),
                                ("test", {"p": 1.0}, "'test' has no numeric 'auc'"),
                                ("test", {"auc": 1.0, "p": 1.0, "p_norm": 1.0}, "'test' has no numeric 'sa'"),
                                ("chosen_epoch", 4, "'val_auc' has no number for its 'chosen_epoch' 4"),
                                ("budget", {"epochs": 2}, "'budget' is not {epochs, samples_per_epoch, eval_every}"),
                                ("holdout", {"p": 1.0}, "'holdout' has no numeric 'auc'")):
        path.write_text(json.dumps({**stale, key: value} if value is not None else
                                   {k: v for k, v in stale.items() if k != key}))
        with pytest.raises(DataError, match=message):
            load_records(variant, TINY)


def test_reproduce_checks_its_options_before_it_generates_a_benchmark(tmp_path: Path) -> None:
    data = tmp_path / "synth"
    for options, message in ((["--variants", "nope"], "--variants: nope not in study 'main'"),
                             (["--jobs", "0"], "--jobs must be at least 1"),
                             (["--seeds", "1,1"], "seed 1 given more than once"),
                             (["--eval_every", "0"], "eval_every must each be >= 1")):
        done = subprocess.run([sys.executable, str(REPO_ROOT / "tracking" / "reproduce.py"), "--study", "main",
                               "--data", str(data), *options], capture_output=True, text=True, check=False)
        assert done.returncode == 2 and message in done.stderr and done.stderr.strip().count("\n") == 0
        assert not data.exists()


def test_the_copy_of_a_study_table_in_the_results_doc_follows_the_table(tmp_path: Path) -> None:
    doc = tmp_path / "results.md"
    doc.write_text("# R\n\nGenerated in `docs/results/main.md`; val curves in it.\n\n| old | row |\n|---|---|\n\n"
                   "Budgets: old\n\nProse after.\n")
    tables.sync_table_copy(doc, "main", ["| a |\n|---|\n| 1 |", "", "Budgets: new"])
    assert doc.read_text() == ("# R\n\nGenerated in `docs/results/main.md`; val curves in it.\n\n"
                               "| a |\n|---|\n| 1 |\n\nBudgets: new\n\nProse after.\n")
    mtime = doc.stat().st_mtime_ns
    tables.sync_table_copy(doc, "main", ["| a |\n|---|\n| 1 |", "", "Budgets: new"])
    tables.sync_table_copy(doc, "ablation", ["| b |"])  # no copy of that table: nothing to do
    assert doc.stat().st_mtime_ns == mtime
    doc.write_text("Generated in `docs/results/main.md`\n\n| a |\nA sentence.\n| b |\n\nBudgets: x\n")
    with pytest.raises(DataError, match=r"results\.md:4: text inside the copy of the table of main\.md"):
        tables.sync_table_copy(doc, "main", ["| c |", "", "Budgets: y"])
