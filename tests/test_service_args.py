"""Each service's command line and its configuration are each other's inverse (cli.services): what `utsim run`
passes a child process is read back as the configuration it meant, for defaults and for every option set."""

from __future__ import annotations

from dataclasses import MISSING, Field, fields, replace

import pytest

from agents.config import AgentHostConfig
from agents.mavlink.config import MavlinkConfig
from cli import services
from cli.main import parse
from medium.config import MediumConfig
from recorder.config import RecorderConfig
from uspace.config import UspaceConfig
from viewer.config import ViewerConfig
from world.config import WorldConfig

KEY = bytes(range(32))

CASES = [
    (WorldConfig("/s/basic.xml", "r1"), services.world_args, services.world_config),
    (WorldConfig("/s/basic.xml", "r1", seed=7, until_s=12.5, control_period_s=0.04, realtime=True, speed=2.5,
                 expect=(("agents", 2), ("medium", 1), ("recorder", 1)), start_timeout_s=9.0, answer_timeout_s=40.0,
                 stats_path="/o/world.stats.json", progress_path="/o/progress.json"),
     services.world_args, services.world_config),
    (WorldConfig("/s/basic.xml", "r1", realtime=True), services.world_args, services.world_config),
    (WorldConfig("/s/basic.xml", "r1", pace=4.0), services.world_args, services.world_config),
    (AgentHostConfig("r1"), services.agents_args, services.agents_config),
    (AgentHostConfig("r1", name="agents-1", share_index=1, share_count=3, join_timeout_s=12.0,
                     mavlink=MavlinkConfig(select="0,2-3", target_host="10.0.0.2", base_port=14640, gcs_port=14650,
                                           bind_host="127.0.0.1", key=KEY),
                     mavlink_ports_file="/o/mavlink-agents-1.json", stats_path="/o/a.json", avoid="tcas"),
     services.agents_args, services.agents_config),
    (AgentHostConfig("r1", mavlink=MavlinkConfig(select="all", server_port=15000)), services.agents_args,
     services.agents_config),
    (MediumConfig("r1"), services.medium_args, services.medium_config),
    (MediumConfig("r1", name="m2", join_timeout_s=5.0, stats_path="/o/m.json"), services.medium_args,
     services.medium_config),
    (UspaceConfig("r1"), services.uspace_args, services.uspace_config),
    (UspaceConfig("r1", name="u2", join_timeout_s=5.0, stats_path="/o/u.json"), services.uspace_args,
     services.uspace_config),
    (RecorderConfig("r1", "/o/run.mcap"), services.recorder_args, services.recorder_config),
    (RecorderConfig("r1", "/o/run.mcap", name="rec2", join_timeout_s=7.0, stats_path="/o/r.json", zstd_level=9),
     services.recorder_args, services.recorder_config),
    (ViewerConfig(), services.viewer_args, services.viewer_config),
    (ViewerConfig(run_id="r1", host="0.0.0.0", port=8099, foxglove_port=8765, max_rate_hz=5.0,
                  scenario_path="/s/basic.xml", join_timeout_s=20.0, exit_on_end=True),
     services.viewer_args, services.viewer_config),
]


@pytest.mark.parametrize("config, to_args, from_args", CASES, ids=lambda c: type(c).__name__ if not callable(c) else "")
def test_a_services_command_line_reads_back_as_the_configuration_it_was_made_from(config, to_args, from_args) -> None:  # type: ignore[no-untyped-def]
    args = to_args(config)
    read = from_args(parse(args))
    if isinstance(config, RecorderConfig):
        read = replace(read, command_line=())  # the recorder keeps its own process's command line
    assert read == config, args


NOT_OPTIONS = {
    WorldConfig: {"recorder_lag_ticks", "end_timeout_s", "link_lease_s"},  # constants; the lease is zenoh's --lease
    AgentHostConfig: {"wait_timeout_s"},        # the world's answer timeout, given in its join reply
    MediumConfig: {"wait_timeout_s"},           # likewise
    RecorderConfig: {"end_timeout_s", "command_line", "visual", "max_backlog", "announce_every"},
    ViewerConfig: {"name"},                     # a view names itself
}
"""Each service config's fields that are not command-line options, and why."""


def _default(f: Field[object]) -> object:
    return f.default_factory() if f.default_factory is not MISSING else f.default


@pytest.mark.parametrize("config_type", list(NOT_OPTIONS), ids=lambda t: t.__name__)
def test_every_field_of_a_services_config_is_an_option_the_round_trip_sets_or_is_said_not_to_be(
        config_type: type) -> None:
    cases = [c for c, _, _ in CASES if type(c) is config_type]  # options that exclude each other: several cases
    set_somewhere = {f.name for c in cases for f in fields(c) if getattr(c, f.name) != _default(f)}
    unset = {f.name for f in fields(config_type)} - set_somewhere
    assert unset == NOT_OPTIONS[config_type], "a new field needs an option here (or a reason in NOT_OPTIONS)"


def test_no_vehicles_means_no_mavlink_options_and_default_values_are_left_out() -> None:
    assert services.mavlink_args(MavlinkConfig()) == []
    assert services.medium_args(MediumConfig("r1")) == ["medium", "--run-id", "r1"]
    assert services.agents_args(AgentHostConfig("r1")) == ["agents", "--run-id", "r1"]
