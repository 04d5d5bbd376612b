"""Run configuration: paper defaults, documented fields, YAML round trip, overrides, stable hash."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from relags.config import (
    HierarchyConfig,
    PruneConfig,
    RunConfig,
    config_hash,
    field_help,
    from_dict,
    load_config,
    save_config,
    to_dict,
)
from relags.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]


def test_defaults_are_the_papers_values():
    c = RunConfig()
    assert c.prune.tau_contrib == 5e-4 and c.prune.enabled is True
    assert (c.hierarchy.knn_k, c.hierarchy.knn_color_weight, c.hierarchy.code_dim) == (10, 0.3, 20)
    assert c.hierarchy.thres_connect == (0.9, 0.7, 0.7) and c.hierarchy.sh_viewpoint == (0.0, -1.0, 3.5)
    assert (c.hierarchy.cp_min_comp, c.hierarchy.cp_iterations, c.hierarchy.cp_split_damp) == (10, 15, 0.7)
    assert c.lift.tau_lang == 3.0 and c.lift.method == "rofa"
    assert c.render.near == 0.2


def test_every_field_of_every_stage_is_documented():
    for f in dataclasses.fields(RunConfig):
        helps = field_help(f.type if isinstance(f.type, type) else type(getattr(RunConfig(), f.name)))
        assert helps and all(h.strip() for h in helps.values()), f.name


def test_configs_are_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        RunConfig().prune.tau_contrib = 1.0  # type: ignore[misc]


def test_hash_is_the_same_in_fresh_processes_with_different_hash_seeds():
    code = (
        "from relags.config import load_config, config_hash, RunConfig;"
        "print(config_hash(RunConfig()), config_hash(load_config(None, ['hierarchy.knn_k=12', 'lift.method=mean'])))"
    )
    outs = set()
    for seed in ("0", "12345"):
        env = {**os.environ, "PYTHONHASHSEED": seed}
        r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, check=True)
        outs.add(r.stdout.strip())
    here = f"{config_hash(RunConfig())} {config_hash(load_config(None, ['hierarchy.knn_k=12', 'lift.method=mean']))}"
    assert outs == {here}
    a, b = here.split()
    assert a != b and len(a) == 16 and int(a, 16) >= 0


def test_hash_depends_on_values_not_on_how_they_were_given(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("prune:\n  tau_contrib: 0.005\n")
    from_file = load_config(p)
    from_set = load_config(None, ["prune.tau_contrib=5e-3"])
    direct = dataclasses.replace(RunConfig(), prune=PruneConfig(tau_contrib=0.005))
    assert config_hash(from_file) == config_hash(from_set) == config_hash(direct)
    assert config_hash(from_file) != config_hash(RunConfig())
    assert config_hash(PruneConfig()) == config_hash(PruneConfig(tau_contrib=5e-4))


def test_yaml_round_trip_preserves_every_value_and_the_hash(tmp_path):
    cfg = load_config(None, ["hierarchy.thres_connect=[0.8, 0.6, 0.5]", "prune.enabled=false", "graph.top_k=5",
                             "encoder.text=/models/clip"])  # fmt: skip
    p = tmp_path / "run.yaml"
    save_config(cfg, p)
    back = load_config(p)
    assert to_dict(back) == to_dict(cfg) and config_hash(back) == config_hash(cfg)
    assert back.hierarchy.thres_connect == (0.8, 0.6, 0.5) and back.prune.enabled is False
    assert yaml.safe_load(p.read_text())["graph"]["top_k"] == 5
    assert sorted(os.listdir(tmp_path)) == ["run.yaml"]  # no temporary file left


def test_save_config_never_touches_a_fixed_temporary_name_beside_the_target(tmp_path):
    other = tmp_path / "run.yaml.tmp"  # what another writer (or a killed one) holds under the old fixed name
    other.write_text("another writer's half file")
    save_config(RunConfig(), tmp_path / "run.yaml")
    assert other.read_text() == "another writer's half file"
    assert load_config(tmp_path / "run.yaml") == RunConfig()
    assert sorted(os.listdir(tmp_path)) == ["run.yaml", "run.yaml.tmp"]


def test_concurrent_save_config_calls_on_one_path_all_succeed_and_leave_one_whole_file(tmp_path):
    from concurrent.futures import ThreadPoolExecutor

    p = tmp_path / "config.yaml"
    cfgs = [load_config(None, [f"hierarchy.knn_k={k}"]) for k in range(1, 17)]
    with ThreadPoolExecutor(8) as pool:
        list(pool.map(lambda c: save_config(c, p), cfgs * 4))  # a shared temporary name fails some renames
    assert load_config(p) in cfgs
    assert sorted(os.listdir(tmp_path)) == ["config.yaml"]


def test_overrides_apply_after_the_file_in_order(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("hierarchy:\n  knn_k: 7\n  seed: 3\n")
    cfg = load_config(p, ["hierarchy.knn_k=9", "hierarchy.knn_k=11", "lift.tau_lang=2"])
    assert (cfg.hierarchy.knn_k, cfg.hierarchy.seed, cfg.lift.tau_lang) == (11, 3, 2.0)
    assert isinstance(cfg.lift.tau_lang, float) and isinstance(cfg.hierarchy.knn_k, int)


@pytest.mark.parametrize(
    "overrides,words",
    [
        (["prune.nope=1"], "config.prune: unknown key 'nope' (known: enabled, tau_contrib)"),
        (["nostage.x=1"], "unknown key 'nostage'"),
        (["prune.tau_contrib"], "expected stage.field=value"),
        (["tau_contrib=1"], "expected stage.field=value"),
        (["prune.enabled=maybe"], "config.prune.enabled: expected bool"),
        (["hierarchy.knn_k=2.5"], "config.hierarchy.knn_k: expected int"),
        (["hierarchy.thres_connect=[1, 2]"], "config.hierarchy.thres_connect: expected"),
        (["prune=3"], "expected stage.field=value"),
    ],
)
def test_bad_overrides_raise_a_clear_config_error(overrides, words):
    with pytest.raises(ConfigError) as ei:
        load_config(None, overrides)
    assert words in str(ei.value) and "\n" not in str(ei.value)


@pytest.mark.parametrize(
    "text,words",
    [
        ("prune:\n  tau: 1\n", "unknown key 'tau'"),
        ("pruning:\n  tau_contrib: 1\n", "unknown key 'pruning'"),
        ("- 1\n- 2\n", "must be a mapping"),
        ("prune: [1, 2\n", "not valid YAML"),
        ("prune: 3\n", "config.prune: expected a mapping"),
    ],
)
def test_bad_config_files_raise_a_clear_config_error(tmp_path, text, words):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(ConfigError) as ei:
        load_config(p)
    assert words in str(ei.value) and "\n" not in str(ei.value)


def test_missing_config_file_names_the_file(tmp_path):
    with pytest.raises(ConfigError, match="cannot read config") as ei:
        load_config(tmp_path / "none.yaml")
    assert str(ei.value).startswith(str(tmp_path / "none.yaml"))


def test_from_dict_builds_one_stage():
    h = from_dict(HierarchyConfig, {"knn_k": 4, "thres_connect": [0.5, 0.5, 0.5]})
    assert h.knn_k == 4 and h.thres_connect == (0.5, 0.5, 0.5) and h.code_dim == 20


def test_cli_config_command_resolves_file_and_sets(tmp_path, capsys):
    from flows.cli import main

    p = tmp_path / "c.yaml"
    p.write_text("prune:\n  tau_contrib: 0.05\n")
    assert main(["config", "--config", str(p), "--set", "lift.method=mean", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    want = load_config(p, ["lift.method=mean"])
    assert out["hash"] == config_hash(want) and out["config"]["prune"]["tau_contrib"] == 0.05


def test_cli_unknown_key_exits_with_code_2_and_one_line(capsys):
    from flows.cli import main

    assert main(["config", "--set", "hierarchy.knn=3"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "unknown key 'knn'" in err and err.startswith("relags: error:")
