"""Scheduled runs: deployments built from the schedule file, nothing served."""

from __future__ import annotations

import pytest

from relags.errors import ConfigError


def test_each_schedule_entry_becomes_a_deployment_with_its_cron_and_parameters(prefect_api, tmp_path):
    from flows.schedule import build_deployments

    f = tmp_path / "schedule.yaml"
    f.write_text(
        "deployments:\n"
        "  - {name: nightly, cron: '0 3 * * *', dataset: synthetic, root: /data/s, out: /data/o, workers: 2, variants: [ablations]}\n"
        "  - {name: weekly-annotate, cron: '30 1 * * 0', timezone: Europe/Berlin, kind: annotate, dataset: scannet, root: /d, out: /o}\n"
    )
    a, b = build_deployments(f)
    assert (a.name, b.name) == ("nightly", "weekly-annotate")
    assert a.schedules[0].schedule.cron == "0 3 * * *" and a.schedules[0].schedule.timezone == "UTC"
    assert b.schedules[0].schedule.cron == "30 1 * * 0" and b.schedules[0].schedule.timezone == "Europe/Berlin"
    assert a.parameters["workers"] == 2 and a.parameters["variants"] == ["ablations"] and a.parameters["kind"] == "benchmark"
    assert b.parameters["kind"] == "annotate" and b.parameters["dataset"] == "scannet"
    assert a.flow_name == "relags-scheduled"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("deployments: []\n", "non-empty 'deployments'"),
        ("deployments:\n  - {name: x, cron: '0 3 * * *', dataset: s, root: r}\n", "missing 'out'"),
        ("deployments:\n  - {name: x, cron: 'every day', dataset: s, root: r, out: o}\n", "invalid cron"),
        ("deployments:\n  - {name: x, cron: '0 3 * * *', dataset: s, root: r, out: o, colour: red}\n", "unknown key 'colour'"),
    ],
)
def test_a_bad_schedule_file_is_refused_with_one_line(prefect_api, tmp_path, text, message):
    from flows.schedule import build_deployments

    f = tmp_path / "s.yaml"
    f.write_text(text)
    with pytest.raises(ConfigError, match=message):
        build_deployments(f)
